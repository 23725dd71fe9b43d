#include "pipeline/geometry/point_cloud.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <unordered_set>

#include "core/error.h"

namespace r3 {

namespace {

uint64_t splitmix64(uint64_t& state) {
  uint64_t z = (state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// Uniform integer in [0, bound] by rejection (no modulo bias): values below
// 2^64 mod range would make the low residues more likely.
uint64_t uniform_upto(uint64_t& state, uint64_t bound) {
  if (bound == UINT64_MAX) return splitmix64(state);
  const uint64_t range = bound + 1;
  const uint64_t threshold = (0 - range) % range;  // 2^64 mod range
  for (;;) {
    uint64_t r = splitmix64(state);
    if (r >= threshold) return r % range;
  }
}

}  // namespace

std::vector<size_t> random_subset_sorted(size_t n, size_t k, uint64_t seed) {
  if (k >= n) {
    std::vector<size_t> all(n);
    for (size_t i = 0; i < n; ++i) all[i] = i;
    return all;
  }
  // Floyd: for j = n-k .. n-1 pick t in [0, j]; insert t, or j if t is taken.
  uint64_t state = seed;
  std::unordered_set<size_t> chosen;
  chosen.reserve(k * 2);
  std::vector<size_t> out;
  out.reserve(k);
  for (size_t j = n - k; j < n; ++j) {
    size_t t = size_t(uniform_upto(state, j));
    size_t pick = chosen.count(t) ? j : t;
    chosen.insert(pick);
    out.push_back(pick);
  }
  std::sort(out.begin(), out.end());
  return out;
}

PointBounds bounds_of(const PointCloud& cloud) {
  PointBounds b;
  for (const auto& p : cloud.xyz) b.add(p);
  return b;
}

PointCloud gather_point_cloud(std::span<const PointmapView> views, const PointCloudOptions& options) {
  PointCloud cloud;
  for (size_t v = 0; v < views.size(); ++v) {
    const PointmapView& view = views[v];
    if (view.width <= 0 || view.height <= 0)
      throw Error("gather_point_cloud: view " + std::to_string(v) + " has size " + std::to_string(view.width) +
                  "x" + std::to_string(view.height));
    const size_t npix = size_t(view.width) * size_t(view.height);
    if (view.xyz_world.size() != npix * 3)
      throw Error("gather_point_cloud: view " + std::to_string(v) + " has " + std::to_string(view.xyz_world.size()) +
                  " xyz values, expected " + std::to_string(npix * 3));
    if (!view.conf.empty() && view.conf.size() != npix)
      throw Error("gather_point_cloud: view " + std::to_string(v) + " has " + std::to_string(view.conf.size()) +
                  " confidences, expected " + std::to_string(npix));
    if (!view.rgb.empty() && view.rgb.size() != npix * 3)
      throw Error("gather_point_cloud: view " + std::to_string(v) + " has " + std::to_string(view.rgb.size()) +
                  " rgb values, expected " + std::to_string(npix * 3));
    for (size_t p = 0; p < npix; ++p) {
      const float c = view.conf.empty() ? 1.0f : view.conf[p];
      if (!view.conf.empty() && !(double(c) > options.min_conf)) continue;
      const float* xyz = &view.xyz_world[p * 3];
      if (!std::isfinite(xyz[0]) || !std::isfinite(xyz[1]) || !std::isfinite(xyz[2])) continue;
      cloud.xyz.emplace_back(xyz[0], xyz[1], xyz[2]);
      if (view.rgb.empty()) {
        cloud.rgb.push_back({128, 128, 128});
      } else {
        cloud.rgb.push_back({view.rgb[p * 3], view.rgb[p * 3 + 1], view.rgb[p * 3 + 2]});
      }
      cloud.conf.push_back(c);
      cloud.image_index.push_back(int32_t(v));
      cloud.pixel_index.push_back(int32_t(p));
    }
  }
  if (options.max_points > 0 && cloud.size() > options.max_points) {
    std::vector<size_t> keep = random_subset_sorted(cloud.size(), options.max_points, options.seed);
    PointCloud sub;
    sub.xyz.reserve(keep.size());
    for (size_t i : keep) {
      sub.xyz.push_back(cloud.xyz[i]);
      sub.rgb.push_back(cloud.rgb[i]);
      sub.conf.push_back(cloud.conf[i]);
      sub.image_index.push_back(cloud.image_index[i]);
      sub.pixel_index.push_back(cloud.pixel_index[i]);
    }
    cloud = std::move(sub);
  }
  return cloud;
}

}  // namespace r3
