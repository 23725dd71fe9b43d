#include "pipeline/evaluation/evaluation_inputs.h"

#include <cmath>
#include <cstdio>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/invalid_setting.h"
#include "model/checkpoint/safetensors.h"
#include "pipeline/evaluation/colmap_reader.h"
#include "pipeline/evaluation/dtu_reader.h"
#include "pipeline/evaluation/seven_scenes_reader.h"
#include "pipeline/export/export_cameras_json.h"
#include "pipeline/export/export_ply.h"

namespace fs = std::filesystem;

namespace r3 {

GroundTruthFormat parse_ground_truth_format(const std::string& name) {
  if (name == "auto") return GroundTruthFormat::Auto;
  if (name == "colmap") return GroundTruthFormat::Colmap;
  if (name == "cameras-json") return GroundTruthFormat::CamerasJson;
  if (name == "7scenes") return GroundTruthFormat::SevenScenes;
  if (name == "dtu") return GroundTruthFormat::Dtu;
  throw InvalidSetting("gt_format", "unknown ground-truth format '" + name + "' (auto, colmap, cameras-json, 7scenes, dtu)");
}

const char* ground_truth_format_name(GroundTruthFormat f) {
  switch (f) {
    case GroundTruthFormat::Auto: return "auto";
    case GroundTruthFormat::Colmap: return "colmap";
    case GroundTruthFormat::CamerasJson: return "cameras-json";
    case GroundTruthFormat::SevenScenes: return "7scenes";
    case GroundTruthFormat::Dtu: return "dtu";
  }
  return "?";
}

namespace {

bool is_colmap_dir(const fs::path& d) {
  return fs::is_regular_file(d / "cameras.bin") || fs::is_regular_file(d / "cameras.txt");
}

// The COLMAP model folder of `path`: itself, or its sparse/0/ (our output folder).
std::string colmap_dir(const std::string& path) {
  if (is_colmap_dir(path)) return path;
  if (is_colmap_dir(fs::path(path) / "sparse" / "0")) return (fs::path(path) / "sparse" / "0").string();
  throw Error(path + ": no COLMAP model (cameras.txt/images.txt/points3D.txt or the .bin files, here or in sparse/0/)");
}

PosedImageSet read_colmap_poses(const std::string& dir, ColmapModel* model_out) {
  const bool binary = fs::is_regular_file(fs::path(dir) / "cameras.bin");
  ColmapModel model = binary ? read_colmap_binary(dir) : read_colmap_text(dir);
  PosedImageSet set = posed_images_from_colmap(model, dir, binary ? "colmap-binary" : "colmap-text");
  if (model_out) *model_out = std::move(model);
  return set;
}

std::vector<Eigen::Vector3f> colmap_points(const ColmapModel& model) {
  std::vector<Eigen::Vector3f> pts;
  pts.reserve(model.points3D.size());
  for (const auto& [id, p] : model.points3D) pts.push_back(p.xyz.cast<float>());
  return pts;
}

CloudSource ply_cloud(const std::string& path, const std::string& what) {
  CloudSource c;
  c.description = what + " " + path;
  c.points = read_ply(path).xyz;
  return c;
}

}  // namespace

PosedImageSet posed_images_from_colmap(const ColmapModel& model, const std::string& path, const std::string& format) {
  PosedImageSet set;
  set.path = path;
  set.format = format;
  for (const auto& [id, im] : model.images) {
    const std::string where = path + ": image " + std::to_string(id) + " (" + im.name + ")";
    if (!im.qvec.allFinite() || !im.tvec.allFinite()) throw Error(where + ": the pose is not finite");
    if (std::abs(im.qvec.norm() - 1.0) > 1e-3)
      throw Error(where + ": the quaternion has norm " + std::to_string(im.qvec.norm()) + ", a rotation needs 1");
    PosedImage p;
    p.name = im.name;
    const Eigen::Quaterniond q(im.qvec[0], im.qvec[1], im.qvec[2], im.qvec[3]);
    p.cam_from_world.rotation = q.normalized().toRotationMatrix();
    p.cam_from_world.translation = im.tvec;
    set.images.push_back(std::move(p));
  }
  return set;
}

PosedImageSet read_cameras_json_poses(const std::string& path) {
  PosedImageSet set;
  set.path = path;
  set.format = "cameras-json";
  const auto images = read_cameras_json(path);
  for (size_t i = 0; i < images.size(); ++i) {
    check_rotation(images[i].cam_from_world.rotation.transpose(),
                   path + ": images[" + std::to_string(i) + "] (" + images[i].name + ").world_from_cam");
    set.images.push_back({images[i].name, images[i].cam_from_world, true, ""});
  }
  return set;
}

GroundTruth read_ground_truth(const std::string& path, GroundTruthFormat format, const std::string& cloud_path,
                              bool load_cloud) {
  if (!fs::exists(path)) throw Error("ground truth " + path + " does not exist");
  if (format == GroundTruthFormat::Auto) {
    if (fs::is_regular_file(path) && fs::path(path).extension() == ".json") format = GroundTruthFormat::CamerasJson;
    else if (!fs::is_directory(path)) throw Error("ground truth " + path + ": a .json file or a folder is expected");
    else if (is_colmap_dir(path) || is_colmap_dir(fs::path(path) / "sparse" / "0")) format = GroundTruthFormat::Colmap;
    else if (fs::is_regular_file(fs::path(path) / "cameras.json")) format = GroundTruthFormat::CamerasJson;
    else if (is_seven_scenes_sequence(path)) format = GroundTruthFormat::SevenScenes;
    else if (is_dtu_scan(path)) format = GroundTruthFormat::Dtu;
    else
      throw Error("ground truth " + path +
                  ": format not recognised (no cameras.json, COLMAP cameras.txt/.bin, frame-*.pose.txt, or DTU Cameras/); "
                  "name it with --gt-format");
  }
  GroundTruth gt;
  switch (format) {
    case GroundTruthFormat::Colmap: {
      ColmapModel model;
      gt.cameras = read_colmap_poses(colmap_dir(path), &model);
      if (load_cloud && cloud_path.empty() && !model.points3D.empty()) {
        gt.cloud.description = "COLMAP points3D of " + gt.cameras.path;
        gt.cloud.points = colmap_points(model);
      }
      break;
    }
    case GroundTruthFormat::CamerasJson:
      gt.cameras = read_cameras_json_poses(fs::is_directory(path) ? (fs::path(path) / "cameras.json").string() : path);
      break;
    case GroundTruthFormat::SevenScenes:
      gt.cameras = read_seven_scenes(path);
      if (load_cloud && cloud_path.empty()) {
        gt.cloud.description = "7-Scenes depth maps of the evaluated frames (fx = fy = 585, cx = 320, cy = 240)";
        gt.cloud.depth_frames = true;
      }
      break;
    case GroundTruthFormat::Dtu: {
      gt.cameras = read_dtu(path);
      const std::string stl = dtu_reference_cloud(path);
      if (load_cloud && cloud_path.empty() && !stl.empty()) gt.cloud = ply_cloud(stl, "DTU STL");
      break;
    }
    case GroundTruthFormat::Auto: break;
  }
  if (load_cloud && !cloud_path.empty()) gt.cloud = ply_cloud(cloud_path, "PLY");
  return gt;
}

Prediction read_prediction(const std::string& path, double min_conf, const std::string& cloud_path, bool load_cloud) {
  if (!fs::exists(path)) throw Error("prediction " + path + " does not exist");
  Prediction pred;
  const fs::path dir(path);
  const fs::path scene = dir / "scene.safetensors";
  if (fs::is_directory(dir) && fs::is_regular_file(scene)) {
    const auto st = SafetensorsFile::open(scene.string());
    const std::string where = scene.string();
    nlohmann::json names;
    try {
      names = nlohmann::json::parse(st.metadata.at("images"));
    } catch (const std::exception&) {
      throw Error(where + ": metadata 'images' is missing or not a JSON list of names");
    }
    const HostTensor& poses = st.at("world_from_cam");
    const size_t n = names.is_array() ? names.size() : 0;
    if (!names.is_array() || poses.shape != std::vector<int64_t>{int64_t(n), 4, 4})
      throw Error(where + ": world_from_cam has shape " + poses.shape_str() + " for " + std::to_string(n) + " image names");
    const std::vector<float> m = poses.to_float();
    std::vector<float> ok(n, 1.f);
    if (st.has("pnp_ok")) ok = st.at("pnp_ok").to_float();
    if (ok.size() != n) throw Error(where + ": pnp_ok has " + std::to_string(ok.size()) + " entries for " + std::to_string(n) + " images");
    pred.cameras.path = path;
    pred.cameras.format = "reconstruct";
    pred.cameras.lists_inputs = true;
    for (size_t i = 0; i < n; ++i) {
      if (!names[i].is_string()) throw Error(where + ": metadata 'images'[" + std::to_string(i) + "] is not a name");
      PosedImage im;
      im.name = names[i].get<std::string>();
      Eigen::Matrix4d w;
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) w(r, c) = m[i * 16 + size_t(r * 4 + c)];
      im.valid = ok[i] != 0 && w.allFinite();
      if (im.valid) {
        // float32 storage: orthonormal to ~1e-7, well inside check_rotation's 1e-4.
        check_rotation(w.topLeftCorner<3, 3>(), where + ": world_from_cam[" + std::to_string(i) + "] (" + im.name + ")");
        im.cam_from_world = Rigid3d::from_matrix(w).inverse();
      }
      pred.cameras.images.push_back(std::move(im));
    }
    if (load_cloud && cloud_path.empty()) {
      const HostTensor& pts = st.at("pts3d");
      const HostTensor& conf = st.at("conf");
      if (pts.shape.size() != 4 || pts.shape[0] != int64_t(n) || pts.shape[3] != 3 || conf.shape.size() != 3 ||
          conf.shape[0] != pts.shape[0] || conf.shape[1] != pts.shape[1] || conf.shape[2] != pts.shape[2])
        throw Error(where + ": pts3d " + pts.shape_str() + " and conf " + conf.shape_str() + " do not fit " +
                    std::to_string(n) + " images");
      const std::vector<float> xyz = pts.to_float(), c = conf.to_float();
      for (size_t p = 0; p < c.size(); ++p) {
        const Eigen::Vector3f x(xyz[3 * p], xyz[3 * p + 1], xyz[3 * p + 2]);
        if (c[p] > min_conf && x.allFinite()) pred.cloud.points.push_back(x);
      }
      char conf_text[32];
      std::snprintf(conf_text, sizeof conf_text, "%g", min_conf);
      pred.cloud.description = "pointmaps of " + where + " with raw confidence > " + conf_text;
    }
  } else if (fs::is_directory(dir) && !is_colmap_dir(dir) && fs::is_regular_file(dir / "cameras.json")) {
    pred.cameras = read_cameras_json_poses((dir / "cameras.json").string());
    if (load_cloud && cloud_path.empty() && fs::is_regular_file(dir / "points.ply"))
      pred.cloud = ply_cloud((dir / "points.ply").string(), "PLY");
  } else if (fs::is_directory(dir)) {
    ColmapModel model;
    pred.cameras = read_colmap_poses(colmap_dir(path), &model);
    if (load_cloud && cloud_path.empty() && !model.points3D.empty()) {
      pred.cloud.description = "COLMAP points3D of " + pred.cameras.path;
      pred.cloud.points = colmap_points(model);
    }
  } else {
    throw Error("prediction " + path + ": a reconstruct output folder or a COLMAP model folder is expected");
  }
  if (load_cloud && !cloud_path.empty()) pred.cloud = ply_cloud(cloud_path, "PLY");
  return pred;
}

}  // namespace r3
