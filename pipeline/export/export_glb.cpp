#include "pipeline/export/export_glb.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <sstream>

#include "core/error.h"
#include "pipeline/geometry/opengl_camera.h"

// tinygltf's implementation is compiled here (and only here).
#define TINYGLTF_IMPLEMENTATION
#include "pipeline/export/tinygltf_config.h"

namespace r3 {
namespace {

constexpr const char* kUnlit = "KHR_materials_unlit";

// One binary buffer with the views and accessors into it.
class BufferBuilder {
 public:
  explicit BufferBuilder(tinygltf::Model& model) : model_(model) { model_.buffers.emplace_back(); }

  // A view of `size` bytes at the start of the buffer that the buffer's data
  // leaves out (the points, which the writer streams in); before any add_view.
  int reserve_view(size_t size, int target, int stride = 0) {
    if (!model_.buffers[0].data.empty()) throw Error("scene.glb: reserved views must come first");
    reserved_ = (reserved_ + 3) / 4 * 4;
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = reserved_;
    view.byteLength = size;
    view.byteStride = size_t(stride);
    view.target = target;
    reserved_ += size;
    model_.bufferViews.push_back(view);
    return int(model_.bufferViews.size()) - 1;
  }
  size_t reserved() const { return (reserved_ + 3) / 4 * 4; }

  // A buffer view of `bytes` (4-byte aligned, as glTF requires of accessors).
  int add_view(const void* bytes, size_t size, int target, int stride = 0) {
    auto& data = model_.buffers[0].data;
    data.resize((data.size() + 3) / 4 * 4, 0);
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = reserved() + data.size();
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
  size_t reserved_ = 0;
};

int add_unlit_material(tinygltf::Model& model, const std::string& name, std::array<uint8_t, 3> rgb) {
  tinygltf::Material m;
  m.name = name;
  m.pbrMetallicRoughness.baseColorFactor = {rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0, 1.0};
  m.pbrMetallicRoughness.metallicFactor = 0.0;
  m.extensions[kUnlit] = tinygltf::Value(tinygltf::Value::Object());
  model.materials.push_back(m);
  return int(model.materials.size()) - 1;
}

std::vector<double> column_major(const Eigen::Matrix4d& m) {
  std::vector<double> out;
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r) out.push_back(m(r, c));
  return out;
}

}  // namespace

std::array<uint8_t, 3> depth_colour(int depth, int max_depth) {
  // Hue from red-orange (root) through green to blue-violet (deepest); full
  // saturation, bright enough to read on the viewer's dark background.
  const double t = max_depth > 0 ? std::clamp(double(depth) / max_depth, 0.0, 1.0) : 0.0;
  const double hue = 10.0 + t * 250.0;  // degrees
  auto channel = [&](double n) {
    const double k = std::fmod(n + hue / 30.0, 12.0);
    const double v = 0.55 - 0.45 * std::max(-1.0, std::min({k - 3.0, 9.0 - k, 1.0}));
    return uint8_t(std::lround(std::clamp(v, 0.0, 1.0) * 255.0));
  };
  return {channel(0), channel(8), channel(4)};
}

namespace {

// The scene's glTF model, but for the points' bytes: the buffer starts with
// `point_count` float xyz positions, then as many colours padded to 4 bytes,
// which the model's buffer data leaves out (`*points_bytes` of them); the
// cameras' bytes follow in the data.
tinygltf::Model scene_model(size_t point_count, const PointBounds& bounds, std::span<const SceneCamera> cameras,
                            double frustum_depth, size_t* points_bytes) {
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

  if (point_count > 0) {
    if (bounds.count != point_count)
      throw Error("scene.glb: the bounds cover " + std::to_string(bounds.count) + " points of " +
                  std::to_string(point_count));
    const std::vector<double> lo = {bounds.lo.x(), bounds.lo.y(), bounds.lo.z()};
    const std::vector<double> hi = {bounds.hi.x(), bounds.hi.y(), bounds.hi.z()};
    tinygltf::Primitive prim;
    prim.mode = TINYGLTF_MODE_POINTS;
    const int position_view = buffers.reserve_view(point_count * 12, TINYGLTF_TARGET_ARRAY_BUFFER);
    prim.attributes["POSITION"] = buffers.add_accessor(position_view, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                                       TINYGLTF_TYPE_VEC3, point_count, false, lo, hi);
    const int colour_view = buffers.reserve_view(point_count * 4, TINYGLTF_TARGET_ARRAY_BUFFER, /*stride=*/4);
    prim.attributes["COLOR_0"] = buffers.add_accessor(colour_view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                                                      TINYGLTF_TYPE_VEC3, point_count, /*normalized=*/true);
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
  *points_bytes = buffers.reserved();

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

  return model;
}

void put_u32(std::string& out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out += char((v >> (8 * i)) & 0xff);
}

}  // namespace

void write_glb(const std::string& path, const PointCloud& cloud, std::span<const SceneCamera> cameras,
               double frustum_depth) {
  GlbWriter w(path, cloud.size(), bounds_of(cloud), cameras, frustum_depth);
  w.add(cloud);
  w.close();
}

GlbWriter::GlbWriter(const std::string& path, size_t count, const PointBounds& bounds,
                     std::span<const SceneCamera> cameras, double frustum_depth)
    : path_(path), count_(count) {
  size_t points_bytes = 0;
  const tinygltf::Model model = scene_model(count, bounds, cameras, frustum_depth, &points_bytes);
  cameras_bytes_ = model.buffers[0].data;
  // tinygltf writes the JSON (its field order and number formatting), here
  // with the cameras' bytes only; the buffer's length then gains the points'.
  std::ostringstream glb;
  tinygltf::TinyGLTF writer;
  if (!writer.WriteGltfSceneToStream(&model, glb, /*prettyPrint=*/false, /*writeBinary=*/true))
    throw Error("cannot write " + path + ": tinygltf did not serialise the scene");
  const std::string bytes = glb.str();
  uint32_t json_length = 0;
  for (int i = 0; i < 4; ++i) json_length |= uint32_t(uint8_t(bytes.at(size_t(12 + i)))) << (8 * i);
  std::string json = bytes.substr(20, json_length);
  while (!json.empty() && json.back() == ' ') json.pop_back();  // tinygltf's chunk padding
  // Quotes inside JSON strings are escaped, so this text occurs once, as the buffer itself.
  const std::string buffer_of = "\"buffers\":[{\"byteLength\":";
  const std::string old_length = buffer_of + std::to_string(cameras_bytes_.size()) + "}]";
  const size_t at = json.find(old_length);
  if (at == std::string::npos || json.find(buffer_of, at + 1) != std::string::npos)
    throw Error("cannot write " + path + ": unexpected glTF JSON from tinygltf (buffer length)");
  const uint64_t bin_bytes = points_bytes + cameras_bytes_.size();
  json.replace(at, old_length.size(), buffer_of + std::to_string(bin_bytes) + "}]");
  while (json.size() % 4) json += ' ';
  bin_padding_ = size_t((4 - bin_bytes % 4) % 4);
  const uint64_t total = 12 + 8 + json.size() + (bin_bytes ? 8 + bin_bytes + bin_padding_ : 0);
  if (total > UINT32_MAX)
    throw Error("cannot write " + path + ": " + std::to_string(count) +
                " points exceed the 4 GiB of a binary glTF file (--max-points subsamples the cloud)");
  std::string header = "glTF";
  put_u32(header, 2);
  put_u32(header, uint32_t(total));
  put_u32(header, uint32_t(json.size()));
  put_u32(header, 0x4E4F534A);  // "JSON"
  header += json;
  if (bin_bytes) {
    put_u32(header, uint32_t(bin_bytes + bin_padding_));
    put_u32(header, 0x004E4942);  // "BIN\0"
  }
  positions_at_ = header.size();
  colours_at_ = positions_at_ + 12 * uint64_t(count);
  cameras_at_ = positions_at_ + points_bytes;
  out_.open(path, std::ios::binary | std::ios::trunc);
  if (!out_) throw Error("cannot write " + path);
  out_.write(header.data(), std::streamsize(header.size()));
  if (!out_) throw Error("write failed: " + path_);
}

void GlbWriter::add(const PointCloud& points) {
  const size_t n = points.size();
  if (points.rgb.size() != n) throw Error("scene.glb: point cloud arrays differ in size (" + path_ + ")");
  if (written_ + n > count_)
    throw Error("scene.glb: more than the " + std::to_string(count_) + " points announced (" + path_ + ")");
  if (n == 0) return;
  std::vector<char> xyz(n * 12);
  std::vector<uint8_t> rgb_padded(n * 4, 255);
  for (size_t i = 0; i < n; ++i) {
    std::memcpy(&xyz[i * 12], points.xyz[i].data(), 12);
    std::memcpy(&rgb_padded[i * 4], points.rgb[i].data(), 3);
  }
  out_.seekp(std::streamoff(positions_at_ + 12 * uint64_t(written_)));
  out_.write(xyz.data(), std::streamsize(xyz.size()));
  out_.seekp(std::streamoff(colours_at_ + 4 * uint64_t(written_)));
  out_.write(reinterpret_cast<const char*>(rgb_padded.data()), std::streamsize(rgb_padded.size()));
  if (!out_) throw Error("write failed: " + path_);
  written_ += n;
}

void GlbWriter::close() {
  if (written_ != count_)
    throw Error("scene.glb: " + std::to_string(written_) + " of the " + std::to_string(count_) +
                " points announced were written (" + path_ + ")");
  out_.seekp(std::streamoff(cameras_at_));
  out_.write(reinterpret_cast<const char*>(cameras_bytes_.data()), std::streamsize(cameras_bytes_.size()));
  const char zeros[4] = {0, 0, 0, 0};
  out_.write(zeros, std::streamsize(bin_padding_));
  out_.close();
  if (!out_) throw Error("write failed: " + path_);
}

}  // namespace r3
