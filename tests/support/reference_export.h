#pragma once
// The reconstruction's output as it was written before the exports streamed
// (everything gathered in memory, then written): the byte-for-byte reference
// of test_streamed_export, and what `regist3r bench export --writer in-memory`
// measures the streamed writer against (not a production path). The old
// writers of scene.glb, viewer.html and points.ply are kept here verbatim (the
// library's now stream); the rest calls what the library still has (gather_point_cloud, build_colmap_model and the
// COLMAP model writers, write_safetensors, the cameras/transforms writers).
// Header only; compiles tinygltf's declarations, whose implementation
// regist3r_export holds.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string_view>

#include "core/error.h"
#include "model/checkpoint/safetensors.h"
#include "pipeline/export/export_cameras_json.h"
#include "pipeline/export/export_colmap.h"
#include "pipeline/export/export_glb.h"
#include "pipeline/export/export_ply.h"
#include "pipeline/export/export_transforms_json.h"
#include "pipeline/export/export_viewer.h"
#include "pipeline/export/scene_cameras.h"
#include "pipeline/export/tinygltf_config.h"
#include "pipeline/geometry/opengl_camera.h"
#include "pipeline/geometry/point_cloud.h"
#include "pipeline/reconstruction_output.h"

namespace r3 {
extern const std::string_view kViewerTemplate;  // regist3r_export's copy of viewer/viewer.html
}

namespace r3::reference {

namespace fs = std::filesystem;

constexpr const char* kUnlit = "KHR_materials_unlit";

// One binary buffer with the views and accessors into it.
class BufferBuilder {
 public:
  explicit BufferBuilder(tinygltf::Model& model) : model_(model) { model_.buffers.emplace_back(); }

  // A buffer view of `bytes` (4-byte aligned, as glTF requires of accessors).
  int add_view(const void* bytes, size_t size, int target, int stride = 0) {
    auto& data = model_.buffers[0].data;
    data.resize((data.size() + 3) / 4 * 4, 0);
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = data.size();
    view.byteLength = size;
    view.byteStride = size_t(stride);
    view.target = target;
    const auto* p = static_cast<const unsigned char*>(bytes);
    data.insert(data.end(), p, p + size);
    model_.bufferViews.push_back(view);
    return int(model_.bufferViews.size()) - 1;
  }

  int add_accessor(int view, int component_type, int type, size_t count, bool normalized = false,
                   std::vector<double> min = {}, std::vector<double> max = {}) {
    tinygltf::Accessor a;
    a.bufferView = view;
    a.componentType = component_type;
    a.type = type;
    a.count = count;
    a.normalized = normalized;
    a.minValues = std::move(min);
    a.maxValues = std::move(max);
    model_.accessors.push_back(a);
    return int(model_.accessors.size()) - 1;
  }

  // Float VEC3 positions with the min/max glTF requires of POSITION.
  int add_positions(const std::vector<float>& xyz) {
    std::vector<double> lo(3, INFINITY), hi(3, -INFINITY);
    for (size_t i = 0; i < xyz.size(); ++i) {
      lo[i % 3] = std::min(lo[i % 3], double(xyz[i]));
      hi[i % 3] = std::max(hi[i % 3], double(xyz[i]));
    }
    const int view = add_view(xyz.data(), xyz.size() * sizeof(float), TINYGLTF_TARGET_ARRAY_BUFFER);
    return add_accessor(view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, xyz.size() / 3, false, lo, hi);
  }

 private:
  tinygltf::Model& model_;
};

inline int add_unlit_material(tinygltf::Model& model, const std::string& name, std::array<uint8_t, 3> rgb) {
  tinygltf::Material m;
  m.name = name;
  m.pbrMetallicRoughness.baseColorFactor = {rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0, 1.0};
  m.pbrMetallicRoughness.metallicFactor = 0.0;
  m.extensions[kUnlit] = tinygltf::Value(tinygltf::Value::Object());
  model.materials.push_back(m);
  return int(model.materials.size()) - 1;
}

inline std::vector<double> column_major(const Eigen::Matrix4d& m) {
  std::vector<double> out;
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r) out.push_back(m(r, c));
  return out;
}


inline void old_write_glb(const std::string& path, const PointCloud& cloud, std::span<const SceneCamera> cameras,
               double frustum_depth) {
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "regist3r-vk";
  model.extensionsUsed.push_back(kUnlit);
  BufferBuilder buffers(model);

  tinygltf::Node world;
  world.name = "world";
  Eigen::Matrix4d gltf_from_world = Eigen::Matrix4d::Identity();
  gltf_from_world.topLeftCorner<3, 3>() = opencv_from_opengl_axes();  // self-inverse: also opengl_from_opencv
  world.matrix = column_major(gltf_from_world);
  world.extras = tinygltf::Value(tinygltf::Value::Object{
      {"frame", tinygltf::Value(std::string("reconstruction world = root camera frame, OpenCV axes; this node's "
                                            "matrix turns it y-up"))}});

  if (cloud.size() > 0) {
    std::vector<float> xyz;
    xyz.reserve(cloud.size() * 3);
    std::vector<uint8_t> rgb_padded(cloud.size() * 4, 255);
    for (size_t i = 0; i < cloud.size(); ++i) {
      xyz.insert(xyz.end(), {cloud.xyz[i].x(), cloud.xyz[i].y(), cloud.xyz[i].z()});
      std::memcpy(&rgb_padded[i * 4], cloud.rgb[i].data(), 3);
    }
    tinygltf::Primitive prim;
    prim.mode = TINYGLTF_MODE_POINTS;
    prim.attributes["POSITION"] = buffers.add_positions(xyz);
    const int colour_view =
        buffers.add_view(rgb_padded.data(), rgb_padded.size(), TINYGLTF_TARGET_ARRAY_BUFFER, /*stride=*/4);
    prim.attributes["COLOR_0"] = buffers.add_accessor(colour_view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                                                      TINYGLTF_TYPE_VEC3, cloud.size(), /*normalized=*/true);
    prim.material = add_unlit_material(model, "points", {255, 255, 255});
    tinygltf::Mesh mesh;
    mesh.name = "points";
    mesh.primitives.push_back(prim);
    model.meshes.push_back(mesh);
    tinygltf::Node node;
    node.name = "points";
    node.mesh = int(model.meshes.size()) - 1;
    model.nodes.push_back(node);
    world.children.push_back(int(model.nodes.size()) - 1);
  }

  int max_depth = 0;
  for (const auto& c : cameras) max_depth = std::max(max_depth, c.depth);
  std::vector<int> material_of_depth(size_t(max_depth) + 1, -1);
  // Frustum edges: apex (0) to each corner (1..4), then the image rim.
  const std::vector<uint16_t> frustum_lines = {0, 1, 0, 2, 0, 3, 0, 4, 1, 2, 2, 3, 3, 4, 4, 1};
  const int index_view = buffers.add_view(frustum_lines.data(), frustum_lines.size() * sizeof(uint16_t),
                                          TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
  const int index_accessor = buffers.add_accessor(index_view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT,
                                                  TINYGLTF_TYPE_SCALAR, frustum_lines.size());
  for (const auto& c : cameras) {
    if (!c.registered) continue;
    const size_t d = size_t(std::max(0, c.depth));
    if (material_of_depth[d] < 0)
      material_of_depth[d] = add_unlit_material(model, "depth " + std::to_string(d), depth_colour(c.depth, max_depth));
    // The frustum in the node's (OpenGL camera) frame.
    std::vector<float> xyz = {0, 0, 0};
    for (const auto& corner_cv : frustum_corners_cam(c.camera, frustum_depth)) {
      const Eigen::Vector3d corner_gl = opencv_from_opengl_axes() * corner_cv;
      xyz.insert(xyz.end(), {float(corner_gl.x()), float(corner_gl.y()), float(corner_gl.z())});
    }
    tinygltf::Primitive prim;
    prim.mode = TINYGLTF_MODE_LINE;
    prim.attributes["POSITION"] = buffers.add_positions(xyz);
    prim.indices = index_accessor;
    prim.material = material_of_depth[d];
    tinygltf::Mesh mesh;
    mesh.name = "frustum " + c.name;
    mesh.primitives.push_back(prim);
    model.meshes.push_back(mesh);

    tinygltf::Camera camera;
    camera.name = c.name;
    camera.type = "perspective";
    camera.perspective.aspectRatio = double(c.camera.width) / c.camera.height;
    camera.perspective.yfov = 2.0 * std::atan(0.5 * c.camera.height / c.camera.fy);
    camera.perspective.znear = 0.01 * frustum_depth;
    // tinygltf 2.7 always writes zfar (and 0 is invalid), so no infinite
    // projection: far enough for the scene, 100x the median camera spacing.
    camera.perspective.zfar = 1000.0 * frustum_depth;
    model.cameras.push_back(camera);

    tinygltf::Node node;
    node.name = c.name;
    node.mesh = int(model.meshes.size()) - 1;
    node.camera = int(model.cameras.size()) - 1;
    node.matrix = column_major(world_from_opengl_cam(c.cam_from_world.inverse()));
    const std::string parent = c.parent >= 0 && size_t(c.parent) < cameras.size() ? cameras[size_t(c.parent)].name : "";
    node.extras = tinygltf::Value(tinygltf::Value::Object{{"image", tinygltf::Value(c.image_file)},
                                                          {"depth", tinygltf::Value(c.depth)},
                                                          {"parent", tinygltf::Value(parent)}});
    model.nodes.push_back(node);
    world.children.push_back(int(model.nodes.size()) - 1);
  }

  model.nodes.push_back(world);
  tinygltf::Scene scene;
  scene.name = "reconstruction";
  scene.nodes = {int(model.nodes.size()) - 1};
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  tinygltf::TinyGLTF writer;
  std::error_code ec;
  std::filesystem::remove(path, ec);
  if (!writer.WriteGltfSceneToFile(&model, path, /*embedImages=*/false, /*embedBuffers=*/true,
                                   /*prettyPrint=*/false, /*writeBinary=*/true) ||
      !std::filesystem::exists(path))
    throw Error("cannot write " + path);
}


// The scripts inlined, in load order, relative to the three.js folder.
const char* const kThreeJsFiles[] = {"three.min.js", "examples/js/controls/OrbitControls.js"};

inline std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot read " + path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline void replace_all(std::string& text, std::string_view from, std::string_view to) {
  for (size_t pos = text.find(from); pos != std::string::npos; pos = text.find(from, pos + to.size()))
    text.replace(pos, from.size(), to);
}

// Text that is safe inside a <script> element: "</" (which could close it)
// becomes "<\/", the same characters in JavaScript strings, regular expressions
// and JSON.
inline std::string script_safe(std::string text) {
  replace_all(text, "</", "<\\/");
  return text;
}

inline void fill(std::string& page, std::string_view placeholder, const std::string& content) {
  const size_t pos = page.find(placeholder);
  if (pos == std::string::npos) throw Error("viewer template lacks " + std::string(placeholder));
  page.replace(pos, placeholder.size(), content);
}

inline std::string base64(const void* data, size_t size) {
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

inline nlohmann::json vec3(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }


inline void old_write_viewer_html(const std::string& path, const PointCloud& cloud, size_t total_points,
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


inline void old_write_ply(const std::string& path, const PointCloud& cloud, bool with_confidence) {
  const size_t n = cloud.size();
  if (cloud.rgb.size() != n || (with_confidence && cloud.conf.size() != n))
    throw Error("write_ply: point cloud arrays have different sizes (" + path + ")");
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw Error("cannot open " + path + " for writing");
  std::ostringstream header;
  header << "ply\nformat binary_little_endian 1.0\ncomment regist3r-vk point cloud\n"
         << "element vertex " << n << "\n"
         << "property float x\nproperty float y\nproperty float z\n"
         << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (with_confidence) header << "property float confidence\n";
  header << "end_header\n";
  const std::string h = header.str();
  f.write(h.data(), std::streamsize(h.size()));

  const size_t stride = 15 + (with_confidence ? 4 : 0);
  std::vector<char> buf;
  const size_t chunk = 1 << 16;
  for (size_t start = 0; start < n; start += chunk) {
    const size_t end = std::min(n, start + chunk);
    buf.resize((end - start) * stride);
    char* o = buf.data();
    for (size_t i = start; i < end; ++i) {
      std::memcpy(o, cloud.xyz[i].data(), 12);
      std::memcpy(o + 12, cloud.rgb[i].data(), 3);
      if (with_confidence) std::memcpy(o + 15, &cloud.conf[i], 4);
      o += stride;
    }
    f.write(buf.data(), std::streamsize(buf.size()));
  }
  f.flush();
  if (!f) throw Error("write failed: " + path);
}


inline void old_write_reconstruction(const Reconstruction& rec, const std::string& dir, const OutputOptions& opt) {
  opt.check();
  check_output_dir(dir, opt.overwrite);
  const fs::path final_dir = fs::absolute(dir);
  const fs::path tmp = final_dir.string() + ".partial";
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp);
  try {
    const int n = int(rec.images.size());
    const int H = rec.images[0].height, W = rec.images[0].width;
    const auto names = output_image_names(rec);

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
    for (const auto& [key, value] : scene_metadata(rec, opt)) meta.insert({key, value});  // the large-scene keys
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
    if (rec.ensemble) {  // the ensemble's tensors come after the seven records
      const auto records = scene_record_tensors(rec);
      tensors.insert(tensors.end(), records.begin() + 7, records.end());
    }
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
    if (wants(OutputFormat::Ply)) old_write_ply((tmp / "points.ply").string(), cloud, /*with_confidence=*/true);
    if (wants(OutputFormat::Json)) write_cameras_json((tmp / "cameras.json").string(), registered);
    if (wants(OutputFormat::Colmap) && !registered.empty()) {
      auto model = build_colmap_model(registered, gather_point_cloud(registered_views, po));
      fs::create_directories(tmp / "sparse" / "0");
      write_colmap_text(model, (tmp / "sparse" / "0").string());
      write_colmap_binary(model, (tmp / "sparse" / "0").string());
    }
    if (write_images) write_image_folder((tmp / "images").string(), registered, registered_views);
    const double frustum = frustum_depth(scene_cameras, cloud);
    if (wants(OutputFormat::Glb)) old_write_glb((tmp / "scene.glb").string(), cloud, scene_cameras, frustum);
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
      old_write_viewer_html((tmp / "viewer.html").string(), cloud.size() > opt.viewer_max_points ? shown : cloud,
                        cloud.size(), scene_cameras, frustum, opt.three_js_dir);
    }

    // Swap into place.
    fs::path old;
    if (fs::exists(final_dir)) {
      old = final_dir.string() + ".old-" + std::to_string(::getpid());
      fs::rename(final_dir, old);
    }
    fs::rename(tmp, final_dir);
    if (!old.empty()) fs::remove_all(old, ec);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
}


}  // namespace r3::reference
