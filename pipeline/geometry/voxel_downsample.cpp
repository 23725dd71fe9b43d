#include "pipeline/geometry/voxel_downsample.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

#include "core/error.h"

namespace r3 {

std::vector<Eigen::Vector3f> voxel_downsample(std::span<const Eigen::Vector3f> points, double voxel_size) {
  if (!(voxel_size > 0) || !std::isfinite(voxel_size))
    throw Error("voxel_downsample: voxel size " + std::to_string(voxel_size) + " must be positive");
  if (points.empty()) return {};
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
  for (size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite()) throw Error("voxel_downsample: point " + std::to_string(i) + " is not finite");
    lo = lo.cwiseMin(points[i].cast<double>());
    hi = hi.cwiseMax(points[i].cast<double>());
  }
  // Keys relative to the lowest voxel, 21 bits per axis.
  Eigen::Vector3d base;
  for (int a = 0; a < 3; ++a) base[a] = std::floor(lo[a] / voxel_size);
  constexpr double kMaxCells = double(1 << 21);
  for (int a = 0; a < 3; ++a)
    if (std::floor(hi[a] / voxel_size) - base[a] >= kMaxCells)
      throw Error("voxel_downsample: the cloud spans more than 2^21 voxels of size " + std::to_string(voxel_size) +
                  " along axis " + std::to_string(a) + "; use a larger voxel");
  std::vector<std::pair<uint64_t, uint32_t>> keyed(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    uint64_t key = 0;
    for (int a = 0; a < 3; ++a) {
      const double cell = std::floor(double(points[i][a]) / voxel_size) - base[a];
      key |= uint64_t(std::clamp(cell, 0.0, kMaxCells - 1)) << (21 * a);
    }
    keyed[i] = {key, uint32_t(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<Eigen::Vector3f> out;
  for (size_t b = 0; b < keyed.size();) {
    size_t e = b;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    while (e < keyed.size() && keyed[e].first == keyed[b].first) sum += points[keyed[e++].second].cast<double>();
    out.push_back((sum / double(e - b)).cast<float>());
    b = e;
  }
  return out;
}

}  // namespace r3
