#pragma once
// The cameras of a reconstruction as the scene exports (scene.glb, viewer.html)
// draw them: every input image with its place in the registration tree, and
// for the registered ones (PnP succeeded) a pose and a frustum.
#include <array>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/geometry/camera.h"
#include "pipeline/geometry/point_cloud.h"

namespace r3 {

struct SceneCamera {
  std::string name;           // the input image's name
  std::string image_file;     // its processed image, relative to the output folder; empty: none written
  int parent = -1;            // index into the camera list; -1 for the root
  int depth = 0;              // depth in the registration tree (root 0)
  bool registered = false;    // PnP succeeded: camera and cam_from_world are valid
  std::string status = "ok";  // "ok", or why PnP failed
  PinholeCamera camera;       // processed resolution
  Rigid3d cam_from_world;
};

// Depth (world units) at which frusta are drawn: a tenth of the median distance
// between registered camera centres, as the official demo sizes them, so that
// neighbouring frusta do not overlap; with fewer than two distinct centres, 5% of
// the point cloud's bounding-box diagonal; 0.1 when neither gives a size.
// The upper median (element n/2 of the sorted list) of the finite, positive
// distances between the centres; nullopt when there is none. O(n) memory.
std::optional<double> median_centre_distance(const std::vector<Eigen::Vector3d>& centres);

double frustum_depth(std::span<const SceneCamera> cameras, const PointCloud& cloud);
// The same from the cloud's bounding box (what the streamed exports keep of it).
double frustum_depth(std::span<const SceneCamera> cameras, const PointBounds& cloud_bounds);

// The image's four corners (pixel corners: (-0.5, -0.5) to (W-0.5, H-0.5) in the
// integer-centre convention) at camera depth z = `depth`, OpenCV camera axes,
// in the order top-left, top-right, bottom-right, bottom-left.
std::array<Eigen::Vector3d, 4> frustum_corners_cam(const PinholeCamera& camera, double depth);

}  // namespace r3
