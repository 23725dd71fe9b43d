#include "pipeline/reconstruction_output.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "model/checkpoint/safetensors.h"
#include "pipeline/export/export_cameras_json.h"
#include "pipeline/export/export_colmap.h"
#include "pipeline/export/export_ply.h"
#include "pipeline/geometry/point_cloud.h"

namespace fs = std::filesystem;

namespace r3 {
namespace {

// The processed->original map in the corner-origin convention of camera.h
// from preprocess's integer-centre PixelMapping (same scale; the offsets
// differ by half a pixel in each frame).
PixelToOriginal to_original_map(const PixelMapping& m) {
  PixelToOriginal p;
  p.orig_width = m.orig_w;
  p.orig_height = m.orig_h;
  const Eigen::Vector2d s = m.scale(), o = m.offset();
  p.scale_x = s.x();
  p.scale_y = s.y();
  p.offset_x = o.x() + 0.5 - 0.5 * s.x();
  p.offset_y = o.y() + 0.5 - 0.5 * s.y();
  return p;
}

// Processed image names: the input stem + ".png", made unique and COLMAP-safe.
std::vector<std::string> output_names(const Reconstruction& rec) {
  std::vector<std::string> names;
  std::set<std::string> used;
  for (auto& im : rec.images) {
    std::string stem = colmap_safe_name(fs::path(im.name).stem().string());
    std::string name = stem + ".png";
    for (int k = 1; used.count(name); ++k) name = stem + "_" + std::to_string(k) + ".png";
    used.insert(name);
    names.push_back(name);
  }
  return names;
}

}  // namespace

void OutputOptions::check() const {
  if (std::isnan(min_conf)) throw InvalidSetting("min_conf", "the exported points' confidence threshold is not a number");
}

void check_output_dir(const std::string& dir, bool overwrite) {
  if (dir.empty()) throw InvalidSetting("output", "the output folder name is empty");
  fs::path p = fs::absolute(dir);
  if (fs::exists(p) && !overwrite) throw InvalidSetting("overwrite", "output folder " + dir + " exists");
  if (fs::exists(p) && !fs::is_directory(p)) throw InvalidSetting("output", "output " + dir + " exists and is not a folder");
  if (!fs::is_directory(p.parent_path()))
    throw InvalidSetting("output", "parent folder of " + dir + " does not exist");
}

void write_reconstruction(const Reconstruction& rec, const std::string& dir, const OutputOptions& opt) {
  opt.check();
  check_output_dir(dir, opt.overwrite);
  const fs::path final_dir = fs::absolute(dir);
  const fs::path tmp = final_dir.string() + ".partial";
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp);
  try {
    const int n = int(rec.images.size());
    const int H = rec.images[0].height, W = rec.images[0].width;
    const auto names = output_names(rec);

    // scene.safetensors
    std::vector<float> pts, conf, poses;
    std::vector<int32_t> parent(rec.tree.parent.begin(), rec.tree.parent.end());
    std::vector<int32_t> depth(rec.tree.depth.begin(), rec.tree.depth.end());
    std::vector<uint8_t> ok;
    nlohmann::json failed = nlohmann::json::array(), image_names = nlohmann::json::array();
    for (int i = 0; i < n; ++i) {
      pts.insert(pts.end(), rec.pts3d[size_t(i)].begin(), rec.pts3d[size_t(i)].end());
      conf.insert(conf.end(), rec.conf[size_t(i)].begin(), rec.conf[size_t(i)].end());
      const auto& pr = rec.poses[size_t(i)];
      Eigen::Matrix4d m = pr.world_from_cam.matrix();
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) poses.push_back(pr.ok ? float(m(r, c)) : NAN);
      ok.push_back(pr.ok ? 1 : 0);
      if (!pr.ok) failed.push_back({{"name", rec.images[size_t(i)].name}, {"reason", pr.reason}});
      image_names.push_back(rec.images[size_t(i)].name);
    }
    std::map<std::string, std::string> meta = opt.settings;
    meta["images"] = image_names.dump();
    meta["pnp_failed"] = failed.dump();
    nlohmann::json skipped = nlohmann::json::array();
    for (const auto& sk : rec.skipped_images) skipped.push_back({{"name", sk.name}, {"reason", sk.reason}});
    meta["skipped_images"] = skipped.dump();
    meta["world_frame"] = "camera frame of the root image (OpenCV axes: x right, y down, z forward)";
    meta["focal_estimated"] = rec.focal_estimated ? "true" : "false";
    // Whether registration reused the DUSt3R encoder features (real checkpoints
    // share the target encoder), and how many images Regist3R encoded itself.
    meta["target_encoder_shared"] = rec.shared_target_encoder ? "true" : "false";
    meta["regist3r_target_encodings"] = std::to_string(rec.regist3r_target_encodings);
    write_safetensors((tmp / "scene.safetensors").string(),
                      {{"pts3d", HostTensor::from_floats({n, H, W, 3}, pts)},
                       {"conf", HostTensor::from_floats({n, H, W}, conf)},
                       {"parent", HostTensor::from_vector(DType::I32, {n}, parent)},
                       {"depth", HostTensor::from_vector(DType::I32, {n}, depth)},
                       {"world_from_cam", HostTensor::from_floats({n, 4, 4}, poses)},
                       {"focal", HostTensor::from_floats({1}, {float(rec.focal_px)})},
                       {"pnp_ok", HostTensor::from_vector(DType::U8, {n}, ok)}},
                      meta);

    // Views with colours, the point cloud.
    std::vector<PointmapView> views, registered_views;
    std::vector<RegisteredImage> registered;
    for (int i = 0; i < n; ++i) {
      const PointmapView v = pointmap_view(rec, size_t(i), /*with_colours=*/true);
      views.push_back(v);
      if (!rec.poses[size_t(i)].ok) continue;
      RegisteredImage ri;
      ri.name = names[size_t(i)];
      ri.camera = PinholeCamera::from_focal(W, H, rec.focal_px);
      ri.cam_from_world = rec.poses[size_t(i)].cam_from_world;
      ri.to_original = to_original_map(rec.images[size_t(i)].to_original);
      registered.push_back(ri);
      registered_views.push_back(v);
    }
    PointCloudOptions po;
    po.min_conf = opt.min_conf;
    po.max_points = opt.max_points;
    write_ply((tmp / "points.ply").string(), gather_point_cloud(views, po), /*with_confidence=*/true);
    write_cameras_json((tmp / "cameras.json").string(), registered);
    if (!registered.empty()) {
      auto model = build_colmap_model(registered, gather_point_cloud(registered_views, po));
      fs::create_directories(tmp / "sparse" / "0");
      write_colmap_text(model, (tmp / "sparse" / "0").string());
      write_colmap_binary(model, (tmp / "sparse" / "0").string());
    }
    write_image_folder((tmp / "images").string(), registered, registered_views);

    // Swap into place.
    fs::path old;
    if (fs::exists(final_dir)) {
      old = final_dir.string() + ".old-" + std::to_string(::getpid());
      fs::rename(final_dir, old);
    }
    fs::rename(tmp, final_dir);
    if (!old.empty()) fs::remove_all(old, ec);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
}

}  // namespace r3
