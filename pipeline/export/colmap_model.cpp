#include "pipeline/export/colmap_model.h"

namespace r3 {

namespace {
struct ModelInfo {
  int id;
  const char* name;
  int num_params;
};
// COLMAP's camera model table (src/base/camera_models.h).
constexpr ModelInfo kModels[] = {
    {0, "SIMPLE_PINHOLE", 3}, {1, "PINHOLE", 4},     {2, "SIMPLE_RADIAL", 4},          {3, "RADIAL", 5},
    {4, "OPENCV", 8},         {5, "OPENCV_FISHEYE", 8}, {6, "FULL_OPENCV", 12},        {7, "FOV", 5},
    {8, "SIMPLE_RADIAL_FISHEYE", 4}, {9, "RADIAL_FISHEYE", 5}, {10, "THIN_PRISM_FISHEYE", 12},
};
}  // namespace

int colmap_camera_model_id(const std::string& name) {
  for (const auto& m : kModels)
    if (name == m.name) return m.id;
  return -1;
}

std::string colmap_camera_model_name(int model_id) {
  for (const auto& m : kModels)
    if (model_id == m.id) return m.name;
  return {};
}

int colmap_camera_model_num_params(int model_id) {
  for (const auto& m : kModels)
    if (model_id == m.id) return m.num_params;
  return -1;
}

}  // namespace r3
