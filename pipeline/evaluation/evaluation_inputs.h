#pragma once
// What `regist3r eval` reads: the prediction (a `reconstruct` output folder or
// any COLMAP model) and the ground truth (COLMAP model, cameras.json, 7-Scenes
// sequence, DTU scan), each as named poses plus, where the source has one, a
// point cloud.
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/evaluation/posed_images.h"
#include "pipeline/export/colmap_model.h"

namespace r3 {

enum class GroundTruthFormat { Auto, Colmap, CamerasJson, SevenScenes, Dtu };
// "auto", "colmap", "cameras-json", "7scenes", "dtu"; InvalidSetting of "gt_format" otherwise.
GroundTruthFormat parse_ground_truth_format(const std::string& name);
const char* ground_truth_format_name(GroundTruthFormat format);

struct CloudSource {
  std::string description;             // where the points come from, in words
  std::vector<Eigen::Vector3f> points; // loaded points (empty with `depth_frames`)
  bool depth_frames = false;           // 7-Scenes: back-projected from the evaluated frames' depth maps
};

struct GroundTruth {
  PosedImageSet cameras;
  CloudSource cloud;                   // description empty: no reference cloud
};

// `cloud_path`: a PLY that overrides the format's own reference cloud; with
// `load_cloud` false no points are read. Auto-detection: a .json file, or a
// folder with cameras.json -> cameras-json; a folder with cameras.{txt,bin}
// (or sparse/0/ holding them) -> colmap; frame-*.pose.txt -> 7scenes;
// Cameras/ or Calibration/cal18/ -> dtu. Throws r3::Error naming what is
// missing or malformed.
GroundTruth read_ground_truth(const std::string& path, GroundTruthFormat format, const std::string& cloud_path,
                              bool load_cloud);

struct Prediction {
  PosedImageSet cameras;
  CloudSource cloud;
};

// A `reconstruct` output folder (scene.safetensors: every input image, its
// pose or its PnP failure, and the pointmaps, whose pixels with raw
// confidence > min_conf make the cloud; a folder with only cameras.json and
// points.ply works too), or a COLMAP model folder (text or binary; a folder
// with sparse/0/ is taken as that model), whose points3D make the cloud.
// `cloud_path` overrides the cloud with a PLY.
Prediction read_prediction(const std::string& path, double min_conf, const std::string& cloud_path, bool load_cloud);

// Poses of a COLMAP model's images. Throws r3::Error naming the model and the
// image when a quaternion is not finite or not of unit norm (|q| off by > 1e-3).
PosedImageSet posed_images_from_colmap(const ColmapModel& model, const std::string& path, const std::string& format);
// Poses of a cameras.json (write_cameras_json); rotations checked (check_rotation).
PosedImageSet read_cameras_json_poses(const std::string& path);

}  // namespace r3
