#pragma once
// Reading back what the scene exports wrote (scene.glb through tinygltf's loader,
// transforms.json) and checking it against the data it was written from (the
// point cloud, the cameras), for the export unit tests and the command-line
// tests alike; and the Khronos glTF validator (npm gltf-validator) when installed.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/export/tinygltf_config.h"
#include "pipeline/geometry/camera.h"
#include "pipeline/geometry/opengl_camera.h"
#include "pipeline/geometry/point_cloud.h"
#include "tests/support/golden.h"

namespace r3::test {

inline tinygltf::Model load_glb(const std::string& path) {
  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  const bool ok = loader.LoadBinaryFromFile(&model, &err, &warn, path);
  EXPECT_TRUE(ok) << path << ": " << err;
  EXPECT_TRUE(warn.empty()) << path << ": " << warn;
  return model;
}

// The bytes of an accessor's elements, each `element_size` bytes (stride honoured).
inline std::vector<uint8_t> accessor_bytes(const tinygltf::Model& m, int accessor, size_t element_size) {
  const auto& a = m.accessors.at(size_t(accessor));
  const auto& v = m.bufferViews.at(size_t(a.bufferView));
  const auto& b = m.buffers.at(size_t(v.buffer));
  const size_t stride = v.byteStride ? v.byteStride : element_size;
  std::vector<uint8_t> out;
  for (size_t i = 0; i < a.count; ++i) {
    const size_t at = v.byteOffset + a.byteOffset + i * stride;
    EXPECT_LE(at + element_size, b.data.size());
    if (at + element_size > b.data.size()) break;
    out.insert(out.end(), b.data.begin() + std::ptrdiff_t(at), b.data.begin() + std::ptrdiff_t(at + element_size));
  }
  return out;
}

inline std::vector<float> accessor_floats(const tinygltf::Model& m, int accessor, int components) {
  const auto bytes = accessor_bytes(m, accessor, size_t(components) * 4);
  std::vector<float> out(bytes.size() / 4);
  std::memcpy(out.data(), bytes.data(), bytes.size());
  return out;
}

inline Eigen::Matrix4d node_matrix(const tinygltf::Node& n) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (n.matrix.size() == 16)
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) m(r, c) = n.matrix[size_t(c * 4 + r)];
  return m;
}

// scene.glb holds `cloud` (positions, colours, count, bounds exactly) and one
// camera node per entry of `cameras` (by name), placed at its centre, with a
// perspective camera of its intrinsics and a LINES frustum whose apex is the centre.
inline void expect_glb_matches(const std::string& path, const PointCloud& cloud,
                               const std::vector<RegisteredImage>& cameras) {
  const tinygltf::Model m = load_glb(path);
  ASSERT_EQ(m.scenes.size(), 1u);
  ASSERT_EQ(m.scenes[0].nodes.size(), 1u);
  const tinygltf::Node& world = m.nodes.at(size_t(m.scenes[0].nodes[0]));
  EXPECT_EQ(world.name, "world");
  Eigen::Matrix4d gltf_from_world = Eigen::Matrix4d::Identity();
  gltf_from_world.topLeftCorner<3, 3>() = opencv_from_opengl_axes();
  EXPECT_EQ(node_matrix(world), gltf_from_world);
  std::map<std::string, const tinygltf::Node*> by_name;
  const tinygltf::Node* points = nullptr;
  for (int child : world.children) {
    const auto& n = m.nodes.at(size_t(child));
    if (n.name == "points") points = &n;
    else by_name[n.name] = &n;
  }
  // The point cloud.
  if (cloud.size() == 0) {
    EXPECT_EQ(points, nullptr);
  } else {
    ASSERT_NE(points, nullptr);
    const auto& prim = m.meshes.at(size_t(points->mesh)).primitives.at(0);
    EXPECT_EQ(prim.mode, TINYGLTF_MODE_POINTS);
    const auto& pos = m.accessors.at(size_t(prim.attributes.at("POSITION")));
    ASSERT_EQ(pos.count, cloud.size());
    EXPECT_EQ(pos.componentType, TINYGLTF_COMPONENT_TYPE_FLOAT);
    const auto xyz = accessor_floats(m, prim.attributes.at("POSITION"), 3);
    ASSERT_EQ(xyz.size(), cloud.size() * 3);
    Eigen::Vector3f lo = cloud.xyz[0], hi = cloud.xyz[0];
    for (size_t i = 0; i < cloud.size(); ++i) {
      ASSERT_EQ(Eigen::Vector3f(xyz[i * 3], xyz[i * 3 + 1], xyz[i * 3 + 2]), cloud.xyz[i]) << "point " << i;
      lo = lo.cwiseMin(cloud.xyz[i]);
      hi = hi.cwiseMax(cloud.xyz[i]);
    }
    ASSERT_EQ(pos.minValues.size(), 3u);
    ASSERT_EQ(pos.maxValues.size(), 3u);
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(float(pos.minValues[size_t(k)]), lo[k]);
      EXPECT_EQ(float(pos.maxValues[size_t(k)]), hi[k]);
    }
    const auto& col = m.accessors.at(size_t(prim.attributes.at("COLOR_0")));
    EXPECT_EQ(col.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE);
    EXPECT_TRUE(col.normalized);
    ASSERT_EQ(col.count, cloud.size());
    const auto rgb = accessor_bytes(m, prim.attributes.at("COLOR_0"), 3);
    for (size_t i = 0; i < cloud.size(); ++i)
      ASSERT_EQ((std::array<uint8_t, 3>{rgb[i * 3], rgb[i * 3 + 1], rgb[i * 3 + 2]}), cloud.rgb[i]) << "colour " << i;
  }
  // The cameras.
  EXPECT_EQ(by_name.size(), cameras.size());
  for (const auto& cam : cameras) {
    SCOPED_TRACE(cam.name);
    auto it = by_name.find(cam.name);
    ASSERT_NE(it, by_name.end());
    const tinygltf::Node& n = *it->second;
    const Eigen::Matrix4d world_from_node = node_matrix(n);
    EXPECT_LT((world_from_node.topRightCorner<3, 1>() - camera_center(cam.cam_from_world)).norm(), 1e-9);
    EXPECT_LT((world_from_node - world_from_opengl_cam(cam.cam_from_world.inverse())).norm(), 1e-9);
    ASSERT_GE(n.camera, 0);
    const auto& pc = m.cameras.at(size_t(n.camera));
    EXPECT_EQ(pc.type, "perspective");
    EXPECT_NEAR(pc.perspective.aspectRatio, double(cam.camera.width) / cam.camera.height, 1e-12);
    EXPECT_NEAR(std::tan(pc.perspective.yfov / 2) * cam.camera.fy, cam.camera.height / 2.0, 1e-9);
    const auto& prim = m.meshes.at(size_t(n.mesh)).primitives.at(0);
    EXPECT_EQ(prim.mode, TINYGLTF_MODE_LINE);
    const auto local = accessor_floats(m, prim.attributes.at("POSITION"), 3);
    ASSERT_EQ(local.size(), 15u);
    EXPECT_EQ(local[0], 0.f);  // the apex: the camera centre
    EXPECT_EQ(local[1], 0.f);
    EXPECT_EQ(local[2], 0.f);
    for (size_t k = 1; k < 5; ++k) EXPECT_LT(local[k * 3 + 2], 0.f) << "frustum corner behind the OpenGL camera";
  }
}

// transforms.json refers to images/<name> of each camera, in order, with its
// intrinsics (cx, cy shifted to nerfstudio's +0.5 centres) and its camera-to-world
// with OpenGL axes, checked column by column against world_from_cam.
inline void expect_transforms_match(const std::string& path, const std::vector<RegisteredImage>& cameras,
                                    const std::string& ply_file) {
  std::ifstream f(path);
  ASSERT_TRUE(f.good()) << path;
  const nlohmann::json j = nlohmann::json::parse(f);
  const auto& frames = j.at("frames");
  ASSERT_EQ(frames.size(), cameras.size());
  if (ply_file.empty()) {
    EXPECT_FALSE(j.contains("ply_file_path"));
  } else {
    EXPECT_EQ(j.at("ply_file_path"), ply_file);
  }
  for (size_t i = 0; i < cameras.size(); ++i) {
    const RegisteredImage& cam = cameras[i];
    SCOPED_TRACE(cam.name);
    const auto& fr = frames[i];
    EXPECT_EQ(fr.at("file_path"), "images/" + cam.name);
    auto key = [&](const char* k) { return fr.contains(k) ? fr.at(k) : j.at(k); };
    EXPECT_EQ(key("camera_model"), "OPENCV");
    EXPECT_EQ(key("w").get<int>(), cam.camera.width);
    EXPECT_EQ(key("h").get<int>(), cam.camera.height);
    EXPECT_DOUBLE_EQ(key("fl_x").get<double>(), cam.camera.fx);
    EXPECT_DOUBLE_EQ(key("fl_y").get<double>(), cam.camera.fy);
    EXPECT_DOUBLE_EQ(key("cx").get<double>(), cam.camera.cx + 0.5);
    EXPECT_DOUBLE_EQ(key("cy").get<double>(), cam.camera.cy + 0.5);
    Eigen::Matrix4d t;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) t(r, c) = fr.at("transform_matrix").at(size_t(r)).at(size_t(c)).get<double>();
    const Eigen::Matrix4d w = cam.cam_from_world.inverse().matrix();
    // x right stays, y up = -(y down), z back = -(z forward), the centre stays.
    EXPECT_LT((t.col(0) - w.col(0)).norm(), 1e-9);
    EXPECT_LT((t.col(1) + w.col(1)).norm(), 1e-9);
    EXPECT_LT((t.col(2) + w.col(2)).norm(), 1e-9);
    EXPECT_LT((t.col(3) - w.col(3)).norm(), 1e-9);
  }
}

// The Khronos glTF validator from npm (run by tests/support/validate_gltf.js),
// in the build's node_modules where scripts/setup.sh installs it
// (REGIST3R_GLTF_VALIDATOR_MODULES, set by tests/CMakeLists.txt).
inline bool gltf_validator_available() {
  return std::filesystem::exists(std::string(REGIST3R_GLTF_VALIDATOR_MODULES) + "/gltf-validator") &&
         std::system("node --version > /dev/null 2>&1") == 0;
}

// Runs the validator on `path`; expects no errors and no warnings.
inline void expect_gltf_valid(const std::string& path) {
  if (!gltf_validator_available()) {
    if (in_ci()) {
      ADD_FAILURE() << "the glTF validator is missing under CI: " << REGIST3R_GLTF_VALIDATOR_MODULES
                    << "/gltf-validator (scripts/setup.sh installs it with npm)";
    } else {
      std::printf("[  NOTE    ] glTF validator not installed (%s/gltf-validator; scripts/setup.sh installs it): "
                  "%s not validated\n",
                  REGIST3R_GLTF_VALIDATOR_MODULES, path.c_str());
    }
    return;
  }
  const std::string report = path + ".validation.txt";
  const std::string cmd = std::string("NODE_PATH='") + REGIST3R_GLTF_VALIDATOR_MODULES + "' node '" +
                          REGIST3R_SOURCE_DIR + "/tests/support/validate_gltf.js' '" + path + "' > '" + report +
                          "' 2>&1";
  const int status = std::system(cmd.c_str());
  std::ifstream in(report);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  std::filesystem::remove(report);
  EXPECT_EQ(status, 0) << "glTF validator on " << path << ":\n" << text;
}

}  // namespace r3::test
