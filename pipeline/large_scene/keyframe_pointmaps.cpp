#include "pipeline/large_scene/keyframe_pointmaps.h"

#include <cmath>
#include <map>
#include <nlohmann/json.hpp>

#include "core/invalid_setting.h"
#include "model/checkpoint/safetensors.h"

namespace r3 {
namespace {

std::string shape_text(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? "," : "") + std::to_string(shape[i]);
  return s + "]";
}

}  // namespace

KeyframePointmaps read_keyframe_pointmaps(const std::string& file, const std::vector<std::string>& keyframes,
                                          int W, int H) {
  auto fail = [&](const std::string& what) { throw InvalidSetting("keyframe_pointmaps", "keyframe pointmaps " + file + ": " + what); };
  SafetensorsFile f;
  try {
    f = SafetensorsFile::open(file);
  } catch (const Error& e) {
    fail(e.what());
  }
  auto meta = f.metadata.find("images");
  if (meta == f.metadata.end()) fail("no \"images\" list in the metadata (the image names of the pointmaps)");
  std::vector<std::string> names;
  try {
    for (const auto& name : nlohmann::json::parse(meta->second)) names.push_back(name.get<std::string>());
  } catch (const std::exception&) {
    fail("the metadata \"images\" is not a JSON list of image names");
  }
  std::map<std::string, int64_t> index;
  for (size_t i = 0; i < names.size(); ++i) index.emplace(names[i], int64_t(i));
  std::string missing;
  int missing_count = 0;
  for (const auto& k : keyframes)
    if (!index.count(k)) missing += (missing_count++ ? ", " : "") + k;
  if (missing_count)
    fail(std::to_string(missing_count) + " keyframe(s) missing: " + missing + " (the file has " +
         std::to_string(names.size()) + " images)");
  for (const char* key : {"pts3d", "conf"})
    if (!f.has(key)) fail(std::string("no tensor ") + key);
  const int64_t M = int64_t(names.size());
  const HostTensor& pts = f.at("pts3d");
  const HostTensor& conf = f.at("conf");
  if (pts.shape != std::vector<int64_t>{M, H, W, 3})
    fail("pts3d is " + shape_text(pts.shape) + ", expected " + shape_text({M, H, W, 3}) + " (" + std::to_string(M) +
         " listed images at the processed " + std::to_string(W) + "x" + std::to_string(H) + ")");
  if (conf.shape != std::vector<int64_t>{M, H, W})
    fail("conf is " + shape_text(conf.shape) + ", expected " + shape_text({M, H, W}));
  KeyframePointmaps out;
  const std::vector<float> all_pts = pts.to_float(), all_conf = conf.to_float();
  const size_t per = size_t(H) * size_t(W);
  for (const auto& k : keyframes) {
    const size_t i = size_t(index.at(k));
    std::vector<float> p(all_pts.begin() + long(i * per * 3), all_pts.begin() + long((i + 1) * per * 3));
    std::vector<float> c(all_conf.begin() + long(i * per), all_conf.begin() + long((i + 1) * per));
    size_t bad_points = 0, bad_conf = 0, negative = 0;
    for (float v : p) bad_points += !std::isfinite(v);
    for (float v : c) {
      bad_conf += !std::isfinite(v);
      negative += v < 0;
    }
    if (bad_points) fail("keyframe " + k + " has " + std::to_string(bad_points) + " non-finite pts3d values");
    if (bad_conf) fail("keyframe " + k + " has " + std::to_string(bad_conf) + " non-finite confidences");
    if (negative) fail("keyframe " + k + " has " + std::to_string(negative) + " negative confidences");
    out.pts3d.push_back(std::move(p));
    out.conf.push_back(std::move(c));
  }
  if (f.has("focal")) {
    const HostTensor& focal = f.at("focal");
    if (focal.numel() != 1) fail("focal is " + shape_text(focal.shape) + ", expected [1]");
    const double v = focal.to_float()[0];
    out.focal_px = v;
  }
  return out;
}

}  // namespace r3
