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
  if (const std::string missing = missing_three_js_file(three_js_dir); !missing.empty())
    throw Error("the viewer needs " + missing + " (Debian package libjs-three)");

  // Points as little-endian float32 xyz and uint8 rgb, base64: a third of the
  // size of JSON numbers and decoded by the page without parsing.
  std::vector<float> xyz;
  std::vector<uint8_t> rgb;
  xyz.reserve(cloud.size() * 3);
  rgb.reserve(cloud.size() * 3);
  for (size_t i = 0; i < cloud.size(); ++i) {
    xyz.insert(xyz.end(), {cloud.xyz[i].x(), cloud.xyz[i].y(), cloud.xyz[i].z()});
    rgb.insert(rgb.end(), cloud.rgb[i].begin(), cloud.rgb[i].end());
  }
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
  const nlohmann::json scene = {
      {"points", {{"count", cloud.size()},
                  {"total", total_points},
                  {"xyz", base64(xyz.data(), xyz.size() * sizeof(float))},
                  {"rgb", base64(rgb.data(), rgb.size())}}},
      {"cameras", cams},
      {"root", root},
      {"max_depth", max_depth},
      {"frustum_depth", frustum_depth}};

  std::string page(kViewerTemplate);
  fill(page, "/*R3:THREE_JS*/", script_safe(read_text((std::filesystem::path(three_js_dir) / kThreeJsFiles[0]).string())));
  fill(page, "/*R3:ORBIT_CONTROLS_JS*/",
       script_safe(read_text((std::filesystem::path(three_js_dir) / kThreeJsFiles[1]).string())));
  fill(page, "/*R3:SCENE_JSON*/", script_safe(scene.dump()));
  std::ofstream out(path, std::ios::binary);
  out << page;
  if (!out) throw Error("cannot write " + path);
}

}  // namespace r3
