#include "pipeline/export/export_viewer.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string_view>

#include "core/error.h"
#include "pipeline/export/export_glb.h"

namespace r3 {

extern const std::string_view kViewerTemplate;  // generated from viewer/viewer.html

namespace {

// The scripts inlined, in load order, relative to the three.js folder.
const char* const kThreeJsFiles[] = {"three.min.js", "examples/js/controls/OrbitControls.js"};

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot read " + path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void replace_all(std::string& text, std::string_view from, std::string_view to) {
  for (size_t pos = text.find(from); pos != std::string::npos; pos = text.find(from, pos + to.size()))
    text.replace(pos, from.size(), to);
}

// Text that is safe inside a <script> element: "</" (which could close it)
// becomes "<\/", the same characters in JavaScript strings, regular expressions
// and JSON.
std::string script_safe(std::string text) {
  replace_all(text, "</", "<\\/");
  return text;
}

void fill(std::string& page, std::string_view placeholder, const std::string& content) {
  const size_t pos = page.find(placeholder);
  if (pos == std::string::npos) throw Error("viewer template lacks " + std::string(placeholder));
  page.replace(pos, placeholder.size(), content);
}

std::string base64(const void* data, size_t size) {
  static const char* kDigits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  const auto* p = static_cast<const unsigned char*>(data);
  std::string out;
  out.reserve((size + 2) / 3 * 4);
  for (size_t i = 0; i < size; i += 3) {
    const uint32_t n = uint32_t(p[i]) << 16 | (i + 1 < size ? uint32_t(p[i + 1]) << 8 : 0) | (i + 2 < size ? p[i + 2] : 0);
    out += kDigits[n >> 18 & 63];
    out += kDigits[n >> 12 & 63];
    out += i + 1 < size ? kDigits[n >> 6 & 63] : '=';
    out += i + 2 < size ? kDigits[n & 63] : '=';
  }
  return out;
}

nlohmann::json vec3(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

std::string default_three_js_dir() {
  const char* env = std::getenv("REGIST3R_THREE_JS_DIR");
  return env && *env ? env : "/usr/share/javascript/three";
}

std::string missing_three_js_file(const std::string& three_js_dir) {
  for (const char* f : kThreeJsFiles) {
    const std::string path = (std::filesystem::path(three_js_dir) / f).string();
    if (!std::filesystem::is_regular_file(path)) return path;
  }
  return "";
}

void write_viewer_html(const std::string& path, const PointCloud& cloud, size_t total_points,
                       std::span<const SceneCamera> cameras, double frustum_depth, const std::string& three_js_dir) {
  ViewerWriter w(path, cloud.size(), total_points, cameras, frustum_depth, three_js_dir);
  w.add(cloud);
  w.close();
}

ViewerWriter::ViewerWriter(const std::string& path, size_t count, size_t total_points,
                           std::span<const SceneCamera> cameras, double frustum_depth, const std::string& three_js_dir)
    : path_(path), count_(count) {
  if (const std::string missing = missing_three_js_file(three_js_dir); !missing.empty())
    throw Error("the viewer needs " + missing + " (Debian package libjs-three)");
  int max_depth = 0, root = -1;
  for (size_t i = 0; i < cameras.size(); ++i) {
    max_depth = std::max(max_depth, cameras[i].depth);
    if (cameras[i].parent < 0) root = int(i);
  }
  nlohmann::json cams = nlohmann::json::array();
  for (const auto& c : cameras) {
    const auto colour = depth_colour(c.depth, max_depth);
    nlohmann::json j = {{"name", c.name},     {"image", c.image_file},       {"parent", c.parent},
                        {"depth", c.depth},   {"registered", c.registered},  {"status", c.status},
                        {"colour", {colour[0], colour[1], colour[2]}}};
    if (c.registered) {
      const Rigid3d world_from_cam = c.cam_from_world.inverse();
      j["centre"] = vec3(world_from_cam.translation);
      nlohmann::json corners = nlohmann::json::array();
      for (const auto& corner : frustum_corners_cam(c.camera, frustum_depth)) corners.push_back(vec3(world_from_cam * corner));
      j["corners"] = corners;
    }
    cams.push_back(j);
  }
  // Points as little-endian float32 xyz and uint8 rgb, base64: a third of the
  // size of JSON numbers and decoded by the page without parsing. Their strings
  // are left empty here and streamed in where they go.
  const nlohmann::json scene = {{"points", {{"count", count}, {"total", total_points}, {"xyz", ""}, {"rgb", ""}}},
                                {"cameras", cams},
                                {"root", root},
                                {"max_depth", max_depth},
                                {"frustum_depth", frustum_depth}};

  std::string page(kViewerTemplate);
  fill(page, "/*R3:THREE_JS*/", script_safe(read_text((std::filesystem::path(three_js_dir) / kThreeJsFiles[0]).string())));
  fill(page, "/*R3:ORBIT_CONTROLS_JS*/",
       script_safe(read_text((std::filesystem::path(three_js_dir) / kThreeJsFiles[1]).string())));
  constexpr std::string_view kScene = "/*R3:SCENE_JSON*/";
  const size_t at = page.find(kScene);
  if (at == std::string::npos) throw Error("viewer template lacks " + std::string(kScene));
  const std::string json = script_safe(scene.dump());
  // Quotes inside JSON strings are escaped: these keys occur once, in "points".
  const size_t rgb_at = json.find("\"rgb\":\"") + 7, xyz_at = json.find("\"xyz\":\"") + 7;
  if (rgb_at < 7 || xyz_at < 7 || xyz_at < rgb_at) throw Error("cannot write " + path + ": unexpected scene JSON");
  const std::string before_rgb = page.substr(0, at) + json.substr(0, rgb_at);
  const std::string between = json.substr(rgb_at, xyz_at - rgb_at);
  after_xyz_ = json.substr(xyz_at) + page.substr(at + kScene.size());
  rgb_at_ = before_rgb.size();
  xyz_at_ = rgb_at_ + 4 * uint64_t(count) + between.size();  // base64: 4 characters per 3 bytes
  out_.open(path, std::ios::binary | std::ios::trunc);
  if (!out_) throw Error("cannot write " + path);
  out_.write(before_rgb.data(), std::streamsize(before_rgb.size()));
  out_.seekp(std::streamoff(rgb_at_ + 4 * uint64_t(count)));
  out_.write(between.data(), std::streamsize(between.size()));
  if (!out_) throw Error("cannot write " + path);
}

void ViewerWriter::add(const PointCloud& points) {
  const size_t n = points.size();
  if (points.rgb.size() != n) throw Error("viewer: point cloud arrays differ in size (" + path_ + ")");
  if (written_ + n > count_)
    throw Error("viewer: more than the " + std::to_string(count_) + " points announced (" + path_ + ")");
  if (n == 0) return;
  // Whole points per chunk: 12 and 3 bytes, multiples of 3, so the chunks'
  // base64 joins into that of the whole array.
  std::vector<float> xyz;
  std::vector<uint8_t> rgb;
  xyz.reserve(n * 3);
  rgb.reserve(n * 3);
  for (size_t i = 0; i < n; ++i) {
    xyz.insert(xyz.end(), {points.xyz[i].x(), points.xyz[i].y(), points.xyz[i].z()});
    rgb.insert(rgb.end(), points.rgb[i].begin(), points.rgb[i].end());
  }
  const std::string xyz64 = base64(xyz.data(), xyz.size() * sizeof(float)), rgb64 = base64(rgb.data(), rgb.size());
  out_.seekp(std::streamoff(rgb_at_ + 4 * uint64_t(written_)));
  out_.write(rgb64.data(), std::streamsize(rgb64.size()));
  out_.seekp(std::streamoff(xyz_at_ + 16 * uint64_t(written_)));
  out_.write(xyz64.data(), std::streamsize(xyz64.size()));
  if (!out_) throw Error("cannot write " + path_);
  written_ += n;
}

void ViewerWriter::close() {
  if (written_ != count_)
    throw Error("viewer: " + std::to_string(written_) + " of the " + std::to_string(count_) +
                " points announced were written (" + path_ + ")");
  out_.seekp(std::streamoff(xyz_at_ + 16 * uint64_t(count_)));
  out_.write(after_xyz_.data(), std::streamsize(after_xyz_.size()));
  out_.close();
  if (!out_) throw Error("cannot write " + path_);
}

}  // namespace r3
