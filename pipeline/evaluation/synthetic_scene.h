#pragma once
// Closed-form synthetic scene for oracle tests: the inside of a textured box
// (a room) with textured spheres in it, seen by pinhole cameras placed inside.
// Each pixel's ray (through the pixel centre (x, y), integer convention) is
// intersected exactly with the spheres and the box walls, giving the exact
// world pointmap, the camera-frame pointmap, depth and a procedural colour.
#include <array>
#include <span>
#include <string>
#include <vector>

#include "pipeline/geometry/camera.h"
#include "pipeline/geometry/point_cloud.h"

namespace r3 {

struct SyntheticSphere {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  // world units
  double radius = 0.5;
  std::array<uint8_t, 3> color{200, 60, 60};
};

struct SyntheticScene {
  Eigen::Vector3d box_min{-2.0, -1.5, -2.5};   // room interior, world units
  Eigen::Vector3d box_max{2.0, 1.5, 2.5};
  std::vector<SyntheticSphere> spheres;
  double checker_size = 0.25;                   // wall texture period / 2, world units

  // The room above with three spheres of different sizes and colours.
  static SyntheticScene make_default();
  double extent() const { return (box_max - box_min).norm(); }  // box diagonal, world units
};

struct SyntheticView {
  PinholeCamera camera;
  Rigid3d world_from_cam;
  std::vector<float> xyz_world;   // [H*W*3] exact world points
  std::vector<float> xyz_cam;     // [H*W*3] same points in the camera frame
  std::vector<float> depth;       // [H*W] camera z, world units
  std::vector<uint8_t> rgb;       // [H*W*3]
  std::vector<int32_t> surface;   // [H*W] -1..-6: box face (-1-axis*2-side), k >= 0: sphere k

  Rigid3d cam_from_world() const { return world_from_cam.inverse(); }
  PointmapView view(std::span<const float> conf = {}) const {
    return {camera.width, camera.height, xyz_world, conf, rgb};
  }
};

// Throws r3::Error when the camera centre is not strictly inside the box or is
// inside a sphere, or the camera is degenerate.
SyntheticView render_synthetic_view(const SyntheticScene& scene, const PinholeCamera& camera,
                                    const Rigid3d& world_from_cam);

// Camera at `eye` looking at `target` (OpenCV axes: z forward, y down), with
// the image "up" as close as possible to `up_world`. Returns world_from_cam.
Rigid3d look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                const Eigen::Vector3d& up_world = Eigen::Vector3d(0, 1, 0));

// n cameras on a horizontal circle (radius, height y) around `target`, each
// looking at `target` shifted by a small deterministic offset so that the
// views are not all exactly coplanar/symmetric. world_from_cam for each.
std::vector<Rigid3d> synthetic_camera_ring(int n, double radius, double height, const Eigen::Vector3d& target);

}  // namespace r3
