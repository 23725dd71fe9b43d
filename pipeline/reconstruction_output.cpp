#include "pipeline/reconstruction_output.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "model/checkpoint/safetensors.h"
#include "pipeline/export/export_cameras_json.h"
#include "pipeline/export/export_colmap.h"
#include "pipeline/export/export_glb.h"
#include "pipeline/export/export_ply.h"
#include "pipeline/export/export_transforms_json.h"
#include "pipeline/export/scene_cameras.h"
#include "pipeline/geometry/point_cloud.h"
#include "pipeline/run/partial_run.h"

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

const std::pair<OutputFormat, const char*> kOutputFormatNames[] = {
    {OutputFormat::Ply, "ply"},   {OutputFormat::Colmap, "colmap"},         {OutputFormat::Json, "json"},
    {OutputFormat::Glb, "glb"},   {OutputFormat::Transforms, "transforms"}, {OutputFormat::Viewer, "viewer"}};

// The world's origin and how the large-scene paths made the pointmaps.
void add_large_scene_metadata(const Reconstruction& rec, std::map<std::string, std::string>& meta) {
  const int world = world_frame_image(rec);
  meta["world_frame"] = world >= 0 ? "camera frame of " + rec.images[size_t(world)].name +
                                         " (OpenCV axes: x right, y down, z forward)"
                                   : "the world of the keyframe pointmaps file";
  const RegistrationForest forest = registration_forest(rec);
  if (!rec.keyframe_source.empty()) {
    nlohmann::json keyframes = nlohmann::json::array(), tree = nlohmann::json::object();
    for (int k : forest.roots) keyframes.push_back(rec.images[size_t(k)].name);
    meta["keyframes"] = keyframes.dump();
    meta["keyframe_source"] = rec.keyframe_source;
    // The first-level tree over the keyframes: each keyframe's parent (null for its root).
    if (!rec.keyframe_tree.roots.empty()) {
      for (int k : forest.roots) {
        const int p = rec.keyframe_tree.parent[size_t(k)];
        tree[rec.images[size_t(k)].name] = p < 0 ? nlohmann::json() : nlohmann::json(rec.images[size_t(p)].name);
      }
      meta["keyframe_tree"] = tree.dump();
    }
  }
  if (rec.ensemble) {
    nlohmann::json roots = nlohmann::json::array();
    for (int r : rec.ensemble->roots) roots.push_back(rec.images[size_t(r)].name);
    meta["ensemble_roots"] = roots.dump();
    meta["ensemble_iterations"] = std::to_string(rec.ensemble->iterations);
    nlohmann::json used = nlohmann::json::array();
    for (char u : rec.ensemble->used) used.push_back(bool(u));
    meta["ensemble_runs_used"] = used.dump();
    meta["ensemble_converged"] = rec.ensemble->converged ? "true" : "false";
    std::ostringstream os;
    os.precision(17);
    os << rec.ensemble->objective;
    meta["ensemble_objective"] = os.str();
    os.str("");
    os << rec.ensemble->initial_objective;
    meta["ensemble_initial_objective"] = os.str();
  }
}

// ensemble_run [N]: the run each pointmap came from; ensemble_depth [K,N] and
// ensemble_pnp_ok [K,N]: each image's depth and PnP success in every run.
void add_ensemble_tensors(const EnsembleSummary& e, int n, std::vector<std::pair<std::string, HostTensor>>& tensors) {
  const int K = int(e.roots.size());
  std::vector<int32_t> run(e.pointmap_run.begin(), e.pointmap_run.end()), depth;
  std::vector<uint8_t> posed;
  for (int k = 0; k < K; ++k) {
    depth.insert(depth.end(), e.depth[size_t(k)].begin(), e.depth[size_t(k)].end());
    for (char c : e.posed[size_t(k)]) posed.push_back(c ? 1 : 0);
  }
  tensors.push_back({"ensemble_run", HostTensor::from_vector(DType::I32, {n}, run)});
  tensors.push_back({"ensemble_depth", HostTensor::from_vector(DType::I32, {K, n}, depth)});
  tensors.push_back({"ensemble_pnp_ok", HostTensor::from_vector(DType::U8, {K, n}, posed)});
}

}  // namespace

const char* output_format_name(OutputFormat format) {
  for (const auto& [f, name] : kOutputFormatNames)
    if (f == format) return name;
  return "?";
}

std::set<OutputFormat> all_output_formats() {
  std::set<OutputFormat> all;
  for (const auto& [f, name] : kOutputFormatNames) all.insert(f);
  return all;
}

std::set<OutputFormat> parse_output_formats(const std::string& list) {
  if (list == "all") return all_output_formats();
  std::set<OutputFormat> formats;
  std::string known;
  for (const auto& [f, name] : kOutputFormatNames) known += std::string(known.empty() ? "" : ", ") + name;
  size_t start = 0;
  while (start <= list.size()) {
    const size_t end = std::min(list.find(',', start), list.size());
    const std::string item = list.substr(start, end - start);
    bool found = false;
    for (const auto& [f, name] : kOutputFormatNames)
      if (item == name) {
        formats.insert(f);
        found = true;
      }
    if (!found)
      throw InvalidSetting("exports", "'" + item + "' in the export list '" + list + "' is not an output (" + known +
                                          " or all)");
    start = end + 1;
  }
  return formats;
}

void OutputOptions::check() const {
  if (std::isnan(min_conf)) throw InvalidSetting("min_conf", "the exported points' confidence threshold is not a number");
  if (exports.count(OutputFormat::Viewer))
    if (const std::string missing = missing_three_js_file(three_js_dir); !missing.empty())
      throw InvalidSetting("exports", "the viewer needs " + missing +
                                          " (Debian package libjs-three): install it, or leave viewer out of the exports");
}

std::string OutputOptions::skip_viewer_without_three_js() {
  if (!exports.count(OutputFormat::Viewer)) return "";
  const std::string missing = missing_three_js_file(three_js_dir);
  if (missing.empty()) return "";
  exports.erase(OutputFormat::Viewer);
  return "no viewer.html: it needs " + missing + " (Debian package libjs-three)";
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
    write_reconstruction_files(rec, tmp.string(), opt);
    replace_folder(tmp.string(), final_dir.string());
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
}

void write_reconstruction_files(const Reconstruction& rec, const std::string& folder, const OutputOptions& opt) {
  opt.check();
  const fs::path tmp = folder;
  {
    const int n = int(rec.images.size());
    const int H = rec.images[0].height, W = rec.images[0].width;
    const auto names = output_names(rec);

    // scene.safetensors
    std::vector<float> pts, conf, poses;
    const RegistrationForest forest = registration_forest(rec);
    std::vector<int32_t> parent(forest.parent.begin(), forest.parent.end());
    std::vector<int32_t> depth(forest.depth.begin(), forest.depth.end());
    // The keyframes (roots of the forest; a plain run's root) and the keyframe
    // each image hangs from (-1 for keyframes).
    std::vector<uint8_t> keyframe(size_t(n), 0);
    std::vector<int32_t> tree_root(size_t(n), -1);
    for (int i = 0; i < n; ++i) {
      keyframe[size_t(i)] = forest.depth[size_t(i)] == 0 ? 1 : 0;
      if (!keyframe[size_t(i)]) tree_root[size_t(i)] = forest.tree_root[size_t(i)];
    }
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
    meta["focal_estimated"] = rec.focal_estimated ? "true" : "false";
    // Whether registration reused the DUSt3R encoder features (real checkpoints
    // share the target encoder), and how many images Regist3R encoded itself.
    meta["target_encoder_shared"] = rec.shared_target_encoder ? "true" : "false";
    meta["regist3r_target_encodings"] = std::to_string(rec.regist3r_target_encodings);
    add_large_scene_metadata(rec, meta);
    std::vector<std::pair<std::string, HostTensor>> tensors = {
        {"pts3d", HostTensor::from_floats({n, H, W, 3}, pts)},
        {"conf", HostTensor::from_floats({n, H, W}, conf)},
        {"parent", HostTensor::from_vector(DType::I32, {n}, parent)},
        {"depth", HostTensor::from_vector(DType::I32, {n}, depth)},
        {"keyframe", HostTensor::from_vector(DType::U8, {n}, keyframe)},
        {"tree_root", HostTensor::from_vector(DType::I32, {n}, tree_root)},
        {"world_from_cam", HostTensor::from_floats({n, 4, 4}, poses)},
        {"focal", HostTensor::from_floats({1}, {float(rec.focal_px)})},
        {"pnp_ok", HostTensor::from_vector(DType::U8, {n}, ok)}};
    if (rec.ensemble) add_ensemble_tensors(*rec.ensemble, n, tensors);
    write_safetensors((tmp / "scene.safetensors").string(), tensors, meta);

    // Views with colours, the point cloud.
    auto wants = [&](OutputFormat f) { return opt.exports.count(f) > 0; };
    const bool write_images = wants(OutputFormat::Colmap) || wants(OutputFormat::Transforms) || wants(OutputFormat::Viewer);
    std::vector<PointmapView> views, registered_views;
    std::vector<RegisteredImage> registered;
    std::vector<SceneCamera> scene_cameras;
    for (int i = 0; i < n; ++i) {
      const PointmapView v = pointmap_view(rec, size_t(i), /*with_colours=*/true);
      views.push_back(v);
      const auto& pose = rec.poses[size_t(i)];
      SceneCamera sc;
      sc.name = rec.images[size_t(i)].name;
      sc.parent = forest.parent[size_t(i)];
      sc.depth = forest.depth[size_t(i)];
      sc.registered = pose.ok;
      sc.status = pose.ok ? "ok" : pose.reason;
      sc.camera = PinholeCamera::from_focal(W, H, rec.focal_px);
      if (!pose.ok) {
        scene_cameras.push_back(sc);
        continue;
      }
      sc.cam_from_world = pose.cam_from_world;
      if (write_images) sc.image_file = "images/" + names[size_t(i)];
      scene_cameras.push_back(sc);
      RegisteredImage ri;
      ri.name = names[size_t(i)];
      ri.camera = sc.camera;
      ri.cam_from_world = pose.cam_from_world;
      ri.to_original = to_original_map(rec.images[size_t(i)].to_original);
      registered.push_back(ri);
      registered_views.push_back(v);
    }
    PointCloudOptions po;
    po.min_conf = opt.min_conf;
    po.max_points = opt.max_points;
    PointCloud cloud;
    if (wants(OutputFormat::Ply) || wants(OutputFormat::Glb) || wants(OutputFormat::Viewer))
      cloud = gather_point_cloud(views, po);
    if (wants(OutputFormat::Ply)) write_ply((tmp / "points.ply").string(), cloud, /*with_confidence=*/true);
    if (wants(OutputFormat::Json)) write_cameras_json((tmp / "cameras.json").string(), registered);
    if (wants(OutputFormat::Colmap) && !registered.empty()) {
      auto model = build_colmap_model(registered, gather_point_cloud(registered_views, po));
      fs::create_directories(tmp / "sparse" / "0");
      write_colmap_text(model, (tmp / "sparse" / "0").string());
      write_colmap_binary(model, (tmp / "sparse" / "0").string());
    }
    if (write_images) write_image_folder((tmp / "images").string(), registered, registered_views);
    const double frustum = frustum_depth(scene_cameras, cloud);
    if (wants(OutputFormat::Glb)) write_glb((tmp / "scene.glb").string(), cloud, scene_cameras, frustum);
    if (wants(OutputFormat::Transforms))
      write_transforms_json((tmp / "transforms.json").string(), registered, "images",
                            wants(OutputFormat::Ply) ? "points.ply" : "");
    if (wants(OutputFormat::Viewer)) {
      // A uniform subset when the cloud is larger than a browser draws smoothly.
      PointCloud shown;
      if (cloud.size() > opt.viewer_max_points) {
        for (size_t k : random_subset_sorted(cloud.size(), opt.viewer_max_points, /*seed=*/0)) {
          shown.xyz.push_back(cloud.xyz[k]);
          shown.rgb.push_back(cloud.rgb[k]);
        }
      }
      write_viewer_html((tmp / "viewer.html").string(), cloud.size() > opt.viewer_max_points ? shown : cloud,
                        cloud.size(), scene_cameras, frustum, opt.three_js_dir);
    }
  }
}

}  // namespace r3
