#pragma once
// Per-image pointmaps (non-owning views) and the coloured point cloud gathered
// from them for the exports (PLY, COLMAP points3D).
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

namespace r3 {

// One image's prediction, row-major over pixels (index = y * width + x).
struct PointmapView {
  int width = 0, height = 0;           // pixels
  std::span<const float> xyz_world;    // [H*W*3] world-frame points (reconstruction units)
  std::span<const float> conf;         // [H*W] raw confidence (>= 1); empty = keep every pixel
  std::span<const uint8_t> rgb;        // [H*W*3] processed-image colours; empty = grey 128
};

struct PointCloud {
  std::vector<Eigen::Vector3f> xyz;            // world frame
  std::vector<std::array<uint8_t, 3>> rgb;
  std::vector<float> conf;                     // raw confidence (1 where the view had none)
  std::vector<int32_t> image_index;            // index of the source view
  std::vector<int32_t> pixel_index;            // y * width + x in the source view
  size_t size() const { return xyz.size(); }
};

// The axis-aligned bounding box of some points (count 0: none seen yet).
struct PointBounds {
  Eigen::Vector3f lo = Eigen::Vector3f::Zero(), hi = Eigen::Vector3f::Zero();
  size_t count = 0;
  void add(const Eigen::Vector3f& p) {
    lo = count ? lo.cwiseMin(p) : p;
    hi = count ? hi.cwiseMax(p) : p;
    ++count;
  }
};
PointBounds bounds_of(const PointCloud& cloud);

struct PointCloudOptions {
  // Keep points with raw conf > min_conf. Default ln(3): the official GLB export
  // compares the RAW confidence to log(min_conf_thr=3), not the confidence itself.
  double min_conf = 1.0986122886681098;
  // 0 = keep all; otherwise a uniform random subset of this size (fixed seed,
  // deterministic on every platform; kept points stay in gather order).
  size_t max_points = 0;
  uint64_t seed = 0;
};

// Points of every view that pass the confidence test and are finite, in view
// order then pixel order. Throws r3::Error on inconsistent view sizes.
PointCloud gather_point_cloud(std::span<const PointmapView> views, const PointCloudOptions& options = {});

// Deterministic uniform subset of k out of n indices, sorted ascending
// (splitmix64 + Floyd's algorithm; same result with every standard library).
std::vector<size_t> random_subset_sorted(size_t n, size_t k, uint64_t seed);

}  // namespace r3
