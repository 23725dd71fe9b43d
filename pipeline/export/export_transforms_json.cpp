#include "pipeline/export/export_transforms_json.h"

#include <fstream>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "pipeline/geometry/opengl_camera.h"

namespace r3 {
namespace {

// The intrinsics keys, in nerfstudio's pixel convention (centres at +0.5).
nlohmann::json intrinsics(const PinholeCamera& c) {
  return {{"camera_model", "OPENCV"}, {"fl_x", c.fx}, {"fl_y", c.fy}, {"cx", c.cx + 0.5}, {"cy", c.cy + 0.5},
          {"w", c.width}, {"h", c.height}, {"k1", 0.0}, {"k2", 0.0}, {"p1", 0.0}, {"p2", 0.0}};
}

}  // namespace

void write_transforms_json(const std::string& path, std::span<const RegisteredImage> images,
                           const std::string& image_folder, const std::string& ply_file_path) {
  bool shared = true;
  for (const auto& im : images) shared = shared && intrinsics(im.camera) == intrinsics(images[0].camera);
  nlohmann::json j = nlohmann::json::object();
  if (shared && !images.empty()) j = intrinsics(images[0].camera);
  nlohmann::json frames = nlohmann::json::array();
  for (const auto& im : images) {
    nlohmann::json frame = shared ? nlohmann::json::object() : intrinsics(im.camera);
    frame["file_path"] = image_folder + "/" + im.name;
    const Eigen::Matrix4d m = world_from_opengl_cam(im.cam_from_world.inverse());
    nlohmann::json rows = nlohmann::json::array();
    for (int r = 0; r < 4; ++r) rows.push_back({m(r, 0), m(r, 1), m(r, 2), m(r, 3)});
    frame["transform_matrix"] = rows;
    frames.push_back(frame);
  }
  j["frames"] = frames;
  if (!ply_file_path.empty()) j["ply_file_path"] = ply_file_path;
  std::ofstream out(path);
  out << j.dump(2) << "\n";
  if (!out) throw Error("cannot write " + path);
}

}  // namespace r3
