#include "pipeline/export/scene_cameras.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>

namespace r3 {

double frustum_depth(std::span<const SceneCamera> cameras, const PointCloud& cloud) {
  return frustum_depth(cameras, bounds_of(cloud));
}

namespace {

// Calls f(d) for every finite, positive distance between two centres.
template <class F>
void for_each_centre_distance(const std::vector<Eigen::Vector3d>& centres, F&& f) {
  for (size_t i = 0; i < centres.size(); ++i)
    for (size_t j = i + 1; j < centres.size(); ++j) {
      const double d = (centres[i] - centres[j]).norm();
      if (std::isfinite(d) && d > 0) f(d);
    }
}

uint64_t bits_of(double d) {
  uint64_t b;
  std::memcpy(&b, &d, sizeof b);
  return b;
}

}  // namespace

std::optional<double> median_centre_distance(const std::vector<Eigen::Vector3d>& centres) {
  size_t m = 0;
  for_each_centre_distance(centres, [&](double) { ++m; });
  if (m == 0) return std::nullopt;
  // The k-th smallest (k = m/2, the upper median) by bisection over the bit
  // patterns of the distances, whose order is the numbers' for positive
  // doubles: O(n) memory where the list of all n(n-1)/2 distances was
  // quadratic, and exactly the element nth_element picks from that list.
  const size_t k = m / 2;
  uint64_t lo = 0, hi = bits_of(std::numeric_limits<double>::infinity());  // count(<= lo) <= k < count(<= hi)
  while (hi - lo > 1) {
    const uint64_t mid = lo + (hi - lo) / 2;
    size_t at_most = 0;
    for_each_centre_distance(centres, [&](double d) { at_most += bits_of(d) <= mid; });
    (at_most > k ? hi : lo) = mid;
  }
  double d;
  std::memcpy(&d, &hi, sizeof d);
  return d;
}

double frustum_depth(std::span<const SceneCamera> cameras, const PointBounds& bounds) {
  std::vector<Eigen::Vector3d> centres;
  for (const auto& c : cameras)
    if (c.registered) centres.push_back(camera_center(c.cam_from_world));
  if (const auto median = median_centre_distance(centres)) return 0.1 * *median;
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
