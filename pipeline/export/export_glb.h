#pragma once
// scene.glb: binary glTF 2.0 (written with tinygltf) of the coloured point cloud
// and the registered cameras, the format of the official demo's output, which
// Blender, three.js and most 3D tools open.
//
// Layout:
// - scene 0 has one root node, "world", whose matrix diag(1, -1, -1, 1) turns the
//   reconstruction's world frame (the root camera's OpenCV axes: y down, z forward)
//   into glTF's (y up; the root camera looks down -z), so Y-up tools show the
//   scene upright as the root camera saw it. Everything below it is in
//   reconstruction coordinates, exactly the values of points.ply and cameras.json.
// - node "points": one POINTS primitive, POSITION (float VEC3, with min/max) and
//   COLOR_0 (normalized unsigned byte VEC3 with a 4-byte stride: glTF aligns
//   every vertex attribute to 4 bytes), the cloud in the order given; unlit.
// - one node per registered camera, named by its image: matrix
//   world_from_opengl_cam (its translation is the camera centre), a glTF
//   perspective camera (yfov from fy, aspect W/H) and a LINES mesh of its frustum
//   in the node's frame (apex at the origin, the image corners at `frustum_depth`
//   along -z), coloured by tree depth (depth_colour); extras: image, depth, parent.
#include <array>
#include <cstdint>
#include <fstream>
#include <span>
#include <string>
#include <vector>

#include "pipeline/export/scene_cameras.h"
#include "pipeline/geometry/point_cloud.h"

namespace r3 {

// Throws r3::Error naming the path when the file cannot be written.
void write_glb(const std::string& path, const PointCloud& cloud, std::span<const SceneCamera> cameras,
               double frustum_depth);

// The same file for a cloud that is not in memory: `count` points whose
// bounding box is `bounds` (glTF's POSITION min/max comes before the points),
// handed to add() in order, in chunks (one image's at a time); close() writes
// the cameras and checks that `count` points came. Throws r3::Error naming the
// path on any write failure.
class GlbWriter {
 public:
  GlbWriter(const std::string& path, size_t count, const PointBounds& bounds, std::span<const SceneCamera> cameras,
            double frustum_depth);
  void add(const PointCloud& points);
  void close();

 private:
  std::string path_;
  size_t count_, written_ = 0;
  std::vector<unsigned char> cameras_bytes_;  // the binary buffer after the points
  size_t bin_padding_ = 0;
  uint64_t positions_at_ = 0, colours_at_ = 0, cameras_at_ = 0;  // file offsets
  std::ofstream out_;
};

// The colour a camera at tree depth `depth` (of `max_depth`) is drawn with, in
// scene.glb and viewer.html: from warm (root) to cool (deepest).
std::array<uint8_t, 3> depth_colour(int depth, int max_depth);

}  // namespace r3
