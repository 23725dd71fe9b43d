#include "pipeline/large_scene/keyframes.h"

#include <fstream>
#include <map>

#include "core/invalid_setting.h"

namespace r3 {

std::vector<int> equidistant_keyframes(int count, int n) {
  if (count < 1 || count > n)
    throw InvalidSetting("keyframes", "keyframe count " + std::to_string(count) + " must be between 1 and the " +
                                          std::to_string(n) + " images");
  std::vector<int> keyframes;
  for (int k = 0; k < count; ++k)
    keyframes.push_back(int((int64_t(2 * k + 1) * n) / (int64_t(2) * count)));
  return keyframes;
}

std::vector<int> read_keyframe_list(const std::string& file, const std::vector<std::string>& names) {
  std::ifstream in(file);
  if (!in) throw InvalidSetting("keyframe_list", "cannot read the keyframe list " + file);
  // Name -> image indices (a file name can belong to several inputs).
  std::map<std::string, std::vector<int>> by_name;
  for (size_t i = 0; i < names.size(); ++i) by_name[names[i]].push_back(int(i));
  std::vector<int> keyframes;
  std::map<int, int> line_of;  // image -> the line that named it
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const size_t a = line.find_first_not_of(" \t\r\n"), b = line.find_last_not_of(" \t\r\n");
    if (a == std::string::npos || line[a] == '#') continue;
    const std::string name = line.substr(a, b - a + 1);
    const std::string where = file + " line " + std::to_string(number);
    int image = -1;
    if (auto it = by_name.find(name); it != by_name.end()) {
      if (it->second.size() > 1)
        throw InvalidSetting("keyframe_list", where + ": '" + name + "' names " + std::to_string(it->second.size()) +
                                                  " input images");
      image = it->second[0];
    } else {
      throw InvalidSetting("keyframe_list", where + ": '" + name + "' is not one of the " +
                                                std::to_string(names.size()) + " input images");
    }
    if (auto seen = line_of.find(image); seen != line_of.end())
      throw InvalidSetting("keyframe_list", where + ": '" + name + "' is already a keyframe (line " +
                                                std::to_string(seen->second) + ")");
    line_of[image] = number;
    keyframes.push_back(image);
  }
  if (keyframes.empty()) throw InvalidSetting("keyframe_list", "the keyframe list " + file + " names no image");
  return keyframes;
}

}  // namespace r3
