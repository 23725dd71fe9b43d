#include "pipeline/geometry/icp.h"

#include <atomic>
#include <cmath>
#include <thread>
#include <vector>

#include "core/error.h"
#include "core/invalid_setting.h"
#include "core/parallel.h"
#include "pipeline/geometry/kd_tree3.h"

namespace r3 {

void IcpOptions::check() const {
  if (!(max_distance > 0) || !std::isfinite(max_distance))
    throw InvalidSetting("icp_threshold", "the ICP distance threshold " + std::to_string(max_distance) + " must be positive");
  if (max_iterations < 0)
    throw InvalidSetting("icp_iterations", "the ICP iteration count " + std::to_string(max_iterations) + " must be >= 0");
  if (!(tolerance >= 0) || !std::isfinite(tolerance))
    throw InvalidSetting("icp_tolerance", "the ICP tolerance " + std::to_string(tolerance) + " must be >= 0");
}

namespace {

struct Pairs {
  std::vector<Eigen::Vector3d> src, dst;
  double sum_d2 = 0;
};

// Nearest target point of every transformed source point, pairs within max_distance.
Pairs match(std::span<const Eigen::Vector3f> source, std::span<const Eigen::Vector3f> target, const KdTree3& tree,
            const Similarity3d& sim, double max_distance) {
  const size_t n = source.size(), chunk = 8192;
  std::vector<int64_t> nn(n, -1);
  std::vector<double> d2s(n, 0);
  std::atomic<size_t> next{0};
  auto work = [&] {
    for (size_t b = next.fetch_add(chunk); b < n; b = next.fetch_add(chunk))
      for (size_t i = b; i < std::min(n, b + chunk); ++i) {
        const Eigen::Vector3f q = (sim * source[i].cast<double>()).cast<float>();
        double d2;
        const size_t k = tree.nearest(q, &d2);
        if (d2 <= max_distance * max_distance) {
          nn[i] = int64_t(k);
          d2s[i] = d2;
        }
      }
  };
  run_on_threads(std::max(1u, std::min(std::thread::hardware_concurrency(), unsigned(n / chunk + 1))), work);
  Pairs p;
  for (size_t i = 0; i < n; ++i) {
    if (nn[i] < 0) continue;
    p.src.push_back(source[i].cast<double>());
    p.dst.push_back(target[size_t(nn[i])].cast<double>());
    p.sum_d2 += d2s[i];
  }
  return p;
}

}  // namespace

IcpResult icp_point_to_point(std::span<const Eigen::Vector3f> source, std::span<const Eigen::Vector3f> target,
                             const Similarity3d& initial, const IcpOptions& options) {
  options.check();
  if (source.empty() || target.empty()) throw Error("icp_point_to_point: empty point cloud");
  for (size_t i = 0; i < source.size(); ++i)
    if (!source[i].allFinite()) throw Error("icp_point_to_point: source point " + std::to_string(i) + " is not finite");
  const KdTree3 tree(target);  // checks the target
  IcpResult r;
  r.target_from_source = initial;
  Pairs pairs = match(source, target, tree, initial, options.max_distance);
  r.initial_inlier_fraction = double(pairs.src.size()) / double(source.size());
  double prev_rmse = pairs.src.empty() ? INFINITY : std::sqrt(pairs.sum_d2 / double(pairs.src.size()));
  size_t prev_inliers = pairs.src.size();
  for (int it = 0; it < options.max_iterations; ++it) {
    if (pairs.src.size() < 3) break;
    // Refit on the pairs from the untransformed source, so the fit is the whole
    // transform; rigid mode fits R, t to the source scaled by the initial scale.
    Similarity3d next;
    if (options.estimate_scale) {
      next = umeyama(pairs.src, pairs.dst, UmeyamaOptions{true});
    } else {
      for (auto& x : pairs.src) x *= initial.scale;
      next = umeyama(pairs.src, pairs.dst, UmeyamaOptions{false});
      next.scale = initial.scale;
    }
    r.target_from_source = next;
    r.iterations = it + 1;
    pairs = match(source, target, tree, next, options.max_distance);
    const double rmse = pairs.src.empty() ? INFINITY : std::sqrt(pairs.sum_d2 / double(pairs.src.size()));
    const bool same_inliers = pairs.src.size() == prev_inliers;
    if (same_inliers && std::abs(prev_rmse - rmse) <= options.tolerance * std::max(rmse, 1e-300)) {
      r.converged = true;
      prev_rmse = rmse;
      break;
    }
    prev_rmse = rmse;
    prev_inliers = pairs.src.size();
  }
  r.inliers = pairs.src.size();
  r.inlier_rmse = pairs.src.empty() ? 0 : std::sqrt(pairs.sum_d2 / double(pairs.src.size()));
  r.final_inlier_fraction = double(pairs.src.size()) / double(source.size());
  return r;
}

}  // namespace r3
