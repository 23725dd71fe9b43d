#include "pipeline/evaluation/image_matching.h"

#include <algorithm>
#include <cctype>
#include <map>
#include <regex>

#include "core/error.h"

namespace r3 {

std::string image_match_key(const std::string& name) {
  std::string base = name;
  if (const auto slash = base.find_last_of("/\\"); slash != std::string::npos) base = base.substr(slash + 1);
  if (const auto dot = base.find_last_of('.'); dot != std::string::npos && dot > 0) base = base.substr(0, dot);
  std::transform(base.begin(), base.end(), base.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  static const std::regex dtu_rectified("(rect_[0-9]+)_[0-9]+_r[0-9]+");
  std::smatch m;
  if (std::regex_match(base, m, dtu_rectified)) return m[1].str();
  return base;
}

size_t MatchedImages::num_valid() const { return size_t(std::count(pred_valid.begin(), pred_valid.end(), true)); }

namespace {
std::map<std::string, size_t> keyed(const PosedImageSet& set, const char* side) {
  std::map<std::string, size_t> out;
  for (size_t i = 0; i < set.images.size(); ++i) {
    const auto [it, fresh] = out.emplace(image_match_key(set.images[i].name), i);
    if (!fresh)
      throw Error(std::string(side) + " " + set.path + ": images '" + set.images[it->second].name + "' and '" +
                  set.images[i].name + "' have the same name stem; they cannot be told apart");
  }
  return out;
}
}  // namespace

MatchedImages match_images(const PosedImageSet& pred, const PosedImageSet& gt) {
  const auto pred_keys = keyed(pred, "prediction");
  const auto gt_keys = keyed(gt, "ground truth");
  MatchedImages m;
  for (size_t g = 0; g < gt.images.size(); ++g) {
    const PosedImage& gi = gt.images[g];
    const auto it = pred_keys.find(image_match_key(gi.name));
    if (it == pred_keys.end() && pred.lists_inputs) {
      m.unmatched_gt.push_back(gi.name);
      continue;
    }
    m.names.push_back(gi.name);
    m.gt_index.push_back(g);
    m.gt_cam_from_world.push_back(gi.cam_from_world);
    if (it == pred_keys.end()) {
      m.missing.push_back(gi.name);
      m.pred_cam_from_world.push_back(Rigid3d{});
      m.pred_valid.push_back(false);
      continue;
    }
    const PosedImage& pi = pred.images[it->second];
    m.pred_cam_from_world.push_back(pi.cam_from_world);
    m.pred_valid.push_back(pi.valid);
    if (!pi.valid) m.failed.push_back(gi.name);
  }
  for (const PosedImage& pi : pred.images)
    if (!gt_keys.count(image_match_key(pi.name))) m.unmatched_pred.push_back(pi.name);
  if (m.names.empty())
    throw Error("no image of the prediction (" + pred.path + ", " + std::to_string(pred.images.size()) +
                " images) matches the ground truth (" + gt.path + ", " + std::to_string(gt.images.size()) +
                " images) by name" +
                (pred.images.empty() || gt.images.empty() ? std::string()
                                                           : "; e.g. '" + pred.images[0].name + "' vs '" + gt.images[0].name + "'"));
  return m;
}

}  // namespace r3
