#include "pipeline/export/export_cameras_json.h"

#include <cmath>
#include <fstream>

#include <nlohmann/json.hpp>

#include "core/error.h"

namespace r3 {

void write_cameras_json(const std::string& path, const std::vector<RegisteredImage>& images) {
  nlohmann::ordered_json root;
  root["convention"] = {
      {"world_from_cam", "4x4 row-major, maps camera coordinates (OpenCV: x right, y down, z forward) to world"},
      {"intrinsics", "pixels at processed resolution; pixel (col x, row y) has its centre at (x, y)"},
      {"original", "x_orig = scale_x * x + offset_x (likewise y), corner-origin continuous coordinates"}};
  nlohmann::ordered_json list = nlohmann::ordered_json::array();
  for (const RegisteredImage& im : images) {
    nlohmann::ordered_json e;
    e["name"] = im.name;
    e["width"] = im.camera.width;
    e["height"] = im.camera.height;
    e["fx"] = im.camera.fx;
    e["fy"] = im.camera.fy;
    e["cx"] = im.camera.cx;
    e["cy"] = im.camera.cy;
    const Eigen::Matrix4d m = im.cam_from_world.inverse().matrix();
    nlohmann::ordered_json rows = nlohmann::ordered_json::array();
    for (int r = 0; r < 4; ++r) rows.push_back({m(r, 0), m(r, 1), m(r, 2), m(r, 3)});
    e["world_from_cam"] = rows;
    const PixelToOriginal& o = im.to_original;
    e["original"] = {{"width", o.orig_width},   {"height", o.orig_height},   {"scale_x", o.scale_x},
                     {"scale_y", o.scale_y},    {"offset_x", o.offset_x},    {"offset_y", o.offset_y}};
    list.push_back(std::move(e));
  }
  root["images"] = std::move(list);
  std::ofstream f(path, std::ios::trunc);
  if (!f) throw Error("cannot open " + path + " for writing");
  f << root.dump(2) << '\n';
  f.flush();
  if (!f) throw Error("write failed: " + path);
}

std::vector<RegisteredImage> read_cameras_json(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw Error("cannot open " + path);
  nlohmann::json root;
  try {
    root = nlohmann::json::parse(f);
  } catch (const std::exception& e) {
    throw Error(path + ": " + e.what());
  }
  std::vector<RegisteredImage> out;
  try {
    const auto& list = root.at("images");
    if (!list.is_array()) throw Error(path + ": 'images' is not an array");
    for (size_t i = 0; i < list.size(); ++i) {
      const auto& e = list[i];
      RegisteredImage im;
      im.name = e.at("name").get<std::string>();
      im.camera.width = e.at("width").get<int>();
      im.camera.height = e.at("height").get<int>();
      im.camera.fx = e.at("fx").get<double>();
      im.camera.fy = e.at("fy").get<double>();
      im.camera.cx = e.at("cx").get<double>();
      im.camera.cy = e.at("cy").get<double>();
      const auto& rows = e.at("world_from_cam");
      if (!rows.is_array() || rows.size() != 4) throw Error(path + ": images[" + std::to_string(i) + "].world_from_cam is not 4x4");
      Eigen::Matrix4d m;
      for (int r = 0; r < 4; ++r) {
        if (!rows[r].is_array() || rows[r].size() != 4)
          throw Error(path + ": images[" + std::to_string(i) + "].world_from_cam is not 4x4");
        for (int c = 0; c < 4; ++c) m(r, c) = rows[r][c].get<double>();
      }
      if (!m.allFinite()) throw Error(path + ": images[" + std::to_string(i) + "].world_from_cam is not finite");
      im.cam_from_world = Rigid3d::from_matrix(m).inverse();
      const auto& o = e.at("original");
      im.to_original.orig_width = o.at("width").get<int>();
      im.to_original.orig_height = o.at("height").get<int>();
      im.to_original.scale_x = o.at("scale_x").get<double>();
      im.to_original.scale_y = o.at("scale_y").get<double>();
      im.to_original.offset_x = o.at("offset_x").get<double>();
      im.to_original.offset_y = o.at("offset_y").get<double>();
      out.push_back(std::move(im));
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(path + ": " + e.what());
  }
  return out;
}

}  // namespace r3
