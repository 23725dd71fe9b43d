#include "pipeline/export/scene_cameras.h"

#include <algorithm>
#include <cmath>

namespace r3 {

double frustum_depth(std::span<const SceneCamera> cameras, const PointCloud& cloud) {
  return frustum_depth(cameras, bounds_of(cloud));
}

double frustum_depth(std::span<const SceneCamera> cameras, const PointBounds& bounds) {
  std::vector<Eigen::Vector3d> centres;
  for (const auto& c : cameras)
    if (c.registered) centres.push_back(camera_center(c.cam_from_world));
  std::vector<double> distances;
  for (size_t i = 0; i < centres.size(); ++i)
    for (size_t j = i + 1; j < centres.size(); ++j) {
      const double d = (centres[i] - centres[j]).norm();
      if (std::isfinite(d) && d > 0) distances.push_back(d);
    }
  if (!distances.empty()) {
    auto mid = distances.begin() + std::ptrdiff_t(distances.size() / 2);
    std::nth_element(distances.begin(), mid, distances.end());
    return 0.1 * *mid;
  }
  if (bounds.count > 0) {
    const double diagonal = double((bounds.hi - bounds.lo).norm());
    if (std::isfinite(diagonal) && diagonal > 0) return 0.05 * diagonal;
  }
  return 0.1;
}

std::array<Eigen::Vector3d, 4> frustum_corners_cam(const PinholeCamera& camera, double depth) {
  const double left = -0.5, top = -0.5, right = camera.width - 0.5, bottom = camera.height - 0.5;
  auto corner = [&](double u, double v) {
    return Eigen::Vector3d((u - camera.cx) / camera.fx * depth, (v - camera.cy) / camera.fy * depth, depth);
  };
  return {corner(left, top), corner(right, top), corner(right, bottom), corner(left, bottom)};
}

}  // namespace r3
