#include "pipeline/reconstruction_output.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <optional>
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
#include "pipeline/exported_points.h"
#include "pipeline/geometry/point_cloud.h"
#include "pipeline/run/partial_run.h"

namespace fs = std::filesystem;

namespace r3 {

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

std::vector<std::string> output_image_names(const Reconstruction& rec) {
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

namespace {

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

std::map<std::string, std::string> scene_metadata(const Reconstruction& rec, const OutputOptions& opt) {
  nlohmann::json failed = nlohmann::json::array(), image_names = nlohmann::json::array();
  for (size_t i = 0; i < rec.images.size(); ++i) {
    if (!rec.poses[i].ok) failed.push_back({{"name", rec.images[i].name}, {"reason", rec.poses[i].reason}});
    image_names.push_back(rec.images[i].name);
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
  return meta;
}

std::vector<std::pair<std::string, HostTensor>> scene_record_tensors(const Reconstruction& rec) {
  const int n = int(rec.images.size());
  const RegistrationForest forest = registration_forest(rec);
  std::vector<int32_t> parent(forest.parent.begin(), forest.parent.end());
  std::vector<int32_t> depth(forest.depth.begin(), forest.depth.end());
  // The keyframes (roots of the forest; a plain run's root) and the keyframe
  // each image hangs from (-1 for keyframes).
  std::vector<uint8_t> keyframe(size_t(n), 0), ok;
  std::vector<int32_t> tree_root(size_t(n), -1);
  std::vector<float> poses;
  for (int i = 0; i < n; ++i) {
    keyframe[size_t(i)] = forest.depth[size_t(i)] == 0 ? 1 : 0;
    if (!keyframe[size_t(i)]) tree_root[size_t(i)] = forest.tree_root[size_t(i)];
    const auto& pr = rec.poses[size_t(i)];
    const Eigen::Matrix4d m = pr.world_from_cam.matrix();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) poses.push_back(pr.ok ? float(m(r, c)) : NAN);
    ok.push_back(pr.ok ? 1 : 0);
  }
  std::vector<std::pair<std::string, HostTensor>> tensors = {
      {"parent", HostTensor::from_vector(DType::I32, {n}, parent)},
      {"depth", HostTensor::from_vector(DType::I32, {n}, depth)},
      {"keyframe", HostTensor::from_vector(DType::U8, {n}, keyframe)},
      {"tree_root", HostTensor::from_vector(DType::I32, {n}, tree_root)},
      {"world_from_cam", HostTensor::from_floats({n, 4, 4}, poses)},
      {"focal", HostTensor::from_floats({1}, {float(rec.focal_px)})},
      {"pnp_ok", HostTensor::from_vector(DType::U8, {n}, ok)}};
  if (rec.ensemble) add_ensemble_tensors(*rec.ensemble, n, tensors);
  return tensors;
}

namespace {

// scene.safetensors: pts3d and conf streamed from the images one at a time,
// then the per-image records.
void write_scene_safetensors(const Reconstruction& rec, const std::string& path, const OutputOptions& opt) {
  const int64_t n = int64_t(rec.images.size());
  const int H = rec.images[0].height, W = rec.images[0].width;
  const size_t pixels = size_t(H) * size_t(W);
  // One image's pts3d (channels 3) or conf (1), checked against the first image's size.
  auto stream = [&](int channels) {
    return [&rec, pixels, channels](const SafetensorsSink& sink) {
      for (size_t i = 0; i < rec.images.size(); ++i) {
        const PointmapView v = pointmap_view(rec, i, /*with_colours=*/false);
        const std::span<const float> values = channels == 3 ? v.xyz_world : v.conf;
        if (values.size() != pixels * size_t(channels))
          throw Error("scene.safetensors: image " + rec.images[i].name + " has " + std::to_string(values.size()) +
                      (channels == 3 ? " pointmap" : " confidence") + " values, the scene's " +
                      std::to_string(rec.images[0].width) + "x" + std::to_string(rec.images[0].height) +
                      " images " + std::to_string(pixels * size_t(channels)));
        sink(values.data(), values.size() * sizeof(float));
        release_pointmap_view(rec, i);
      }
    };
  };
  std::vector<StreamedTensor> tensors = {{"pts3d", DType::F32, {n, H, W, 3}, stream(3)},
                                         {"conf", DType::F32, {n, H, W}, stream(1)}};
  const auto records = scene_record_tensors(rec);
  for (const auto& [name, t] : records) {
    const HostTensor* tensor = &t;
    tensors.push_back({name, t.dtype, t.shape, [tensor](const SafetensorsSink& sink) {
                         if (tensor->nbytes) sink(tensor->data, tensor->nbytes);
                       }});
  }
  write_safetensors_streamed(path, tensors, scene_metadata(rec, opt));
}

}  // namespace

void write_reconstruction(const Reconstruction& rec, const std::string& dir, const OutputOptions& opt) {
  opt.check();
  check_output_dir(dir, opt.overwrite);
  const fs::path final_dir = fs::absolute(dir);
  const fs::path tmp = final_dir.string() + ".partial";
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp, ec);
  if (ec || !fs::is_directory(tmp)) throw Error("cannot create the output folder " + tmp.string() + ": " + ec.message());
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
  try {
    const int n = int(rec.images.size());
    const int H = rec.images[0].height, W = rec.images[0].width;
    const auto names = output_image_names(rec);
    write_scene_safetensors(rec, (tmp / "scene.safetensors").string(), opt);

    // The cameras (small per-image records).
    auto wants = [&](OutputFormat f) { return opt.exports.count(f) > 0; };
    const bool write_images = wants(OutputFormat::Colmap) || wants(OutputFormat::Transforms) || wants(OutputFormat::Viewer);
    const RegistrationForest forest = registration_forest(rec);
    std::vector<RegisteredImage> registered;
    std::vector<size_t> registered_index;  // into rec.images
    std::vector<SceneCamera> scene_cameras;
    for (int i = 0; i < n; ++i) {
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
      registered_index.push_back(size_t(i));
    }

    // The point cloud of every image: counted first, then streamed into
    // points.ply, scene.glb and the viewer in one walk over the images.
    PointCloudOptions po;
    po.min_conf = opt.min_conf;
    po.max_points = opt.max_points;
    ExportedPoints cloud;
    if (wants(OutputFormat::Ply) || wants(OutputFormat::Glb) || wants(OutputFormat::Viewer)) {
      std::vector<size_t> every_image(static_cast<size_t>(n));
      for (size_t i = 0; i < every_image.size(); ++i) every_image[i] = i;
      cloud = count_exported_points(rec, std::move(every_image), po);
    }
    const double frustum = frustum_depth(scene_cameras, cloud.bounds);
    std::optional<PlyWriter> ply;
    std::optional<GlbWriter> glb;
    std::optional<ViewerWriter> viewer;
    // A uniform subset when the cloud is larger than a browser draws smoothly.
    const bool viewer_subset = cloud.total > opt.viewer_max_points;
    std::vector<size_t> shown;
    if (wants(OutputFormat::Viewer) && viewer_subset) shown = random_subset_sorted(cloud.total, opt.viewer_max_points, 0);
    if (wants(OutputFormat::Ply)) ply.emplace((tmp / "points.ply").string(), cloud.total, /*with_confidence=*/true);
    if (wants(OutputFormat::Glb)) glb.emplace((tmp / "scene.glb").string(), cloud.total, cloud.bounds, scene_cameras, frustum);
    if (wants(OutputFormat::Viewer))
      viewer.emplace((tmp / "viewer.html").string(), viewer_subset ? shown.size() : cloud.total, cloud.total,
                     scene_cameras, frustum, opt.three_js_dir);
    if (ply || glb || viewer) {
      size_t shown_cursor = 0;
      for_each_exported_image(rec, cloud, /*with_colours=*/true,
                              [&](size_t, size_t first, const PointCloud& points, const PointmapView&) {
                                if (ply) ply->add(points);
                                if (glb) glb->add(points);
                                if (viewer) viewer->add(viewer_subset ? pick_points(points, first, shown, &shown_cursor) : points);
                              });
      if (ply) ply->close();
      if (glb) glb->close();
      if (viewer) viewer->close();
    }

    if (wants(OutputFormat::Json)) write_cameras_json((tmp / "cameras.json").string(), registered);
    // COLMAP's points are those of the registered images alone (max_points
    // applies to them), streamed with the processed images in one more walk.
    const bool colmap = wants(OutputFormat::Colmap) && !registered.empty();
    if (colmap || write_images) {
      const ExportedPoints points =
          colmap ? count_exported_points(rec, registered_index, po) : ExportedPoints{};
      std::optional<ColmapWriter> model;
      if (colmap) model.emplace((tmp / "sparse" / "0").string(), registered, points.kept);
      if (write_images) fs::create_directories(tmp / "images");
      auto write_image = [&](size_t k, const PointmapView& view) {
        write_image_folder((tmp / "images").string(), std::span(&registered[k], 1), std::span(&view, 1));
      };
      if (colmap) {
        for_each_exported_image(rec, points, /*with_colours=*/true,
                                [&](size_t k, size_t, const PointCloud& image_points, const PointmapView& view) {
                                  model->add_image(image_points);
                                  if (write_images) write_image(k, view);
                                });
        model->close();
      } else {
        for (size_t k = 0; k < registered.size(); ++k) {
          const PointmapView view = pointmap_view(rec, registered_index[k], /*with_colours=*/true);
          write_image(k, view);
          release_pointmap_view(rec, registered_index[k]);
        }
      }
    }
    if (wants(OutputFormat::Transforms))
      write_transforms_json((tmp / "transforms.json").string(), registered, "images",
                            wants(OutputFormat::Ply) ? "points.ply" : "");
  } catch (const fs::filesystem_error& e) {
    // A folder that cannot be made (read-only, full): an r3::Error naming it.
    throw Error("cannot write the output folder " + folder + ": " + e.what());
  }
}

}  // namespace r3
