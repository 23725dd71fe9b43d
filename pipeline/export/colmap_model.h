#pragma once
// In-memory COLMAP sparse model (cameras, images, points3D), as in COLMAP's
// text and binary formats (https://colmap.github.io/format.html).
// COLMAP pixel convention: the centre of pixel (col x, row y) is (x+0.5, y+0.5).
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace r3 {

inline constexpr uint64_t kColmapInvalidPoint3DId = UINT64_MAX;  // -1 in the text format

struct ColmapCamera {
  uint32_t camera_id = 0;
  std::string model;             // "PINHOLE", "SIMPLE_PINHOLE", ...
  uint64_t width = 0, height = 0;
  std::vector<double> params;    // PINHOLE: fx, fy, cx, cy (COLMAP convention)
};

struct ColmapImage {
  uint32_t image_id = 0;
  Eigen::Vector4d qvec{1, 0, 0, 0};          // cam_from_world rotation, qw qx qy qz
  Eigen::Vector3d tvec = Eigen::Vector3d::Zero();  // cam_from_world translation
  uint32_t camera_id = 0;
  std::string name;
  std::vector<Eigen::Vector2d> points2D_xy;          // COLMAP pixel coordinates
  std::vector<uint64_t> points2D_point3D_id;         // kColmapInvalidPoint3DId = none
};

struct ColmapTrackElement {
  uint32_t image_id = 0;
  uint32_t point2D_idx = 0;
};

struct ColmapPoint3D {
  uint64_t point3D_id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  std::array<uint8_t, 3> rgb{0, 0, 0};
  double error = 0;                          // mean reprojection error, pixels
  std::vector<ColmapTrackElement> track;
};

struct ColmapModel {
  std::map<uint32_t, ColmapCamera> cameras;
  std::map<uint32_t, ColmapImage> images;
  std::map<uint64_t, ColmapPoint3D> points3D;
};

// COLMAP camera model id <-> name and parameter count; -1 / empty when unknown.
int colmap_camera_model_id(const std::string& name);
std::string colmap_camera_model_name(int model_id);
int colmap_camera_model_num_params(int model_id);

}  // namespace r3
