#pragma once
// Point-to-point ICP (Besl & McKay 1992) refining a similarity that brings a
// source cloud onto a target cloud: each iteration pairs every transformed
// source point with its nearest target point (k-d tree), keeps the pairs closer
// than `max_distance`, and refits a rigid transform (or a similarity) on them
// with Umeyama. It stops after `max_iterations` or when the inlier RMSE and
// the inlier count stop changing (relative RMSE change below `tolerance`).
#include <span>
#include <string>

#include <Eigen/Core>

#include "pipeline/geometry/similarity_alignment.h"

namespace r3 {

struct IcpOptions {
  double max_distance = 0;     // target units; pairs farther apart are ignored (> 0)
  int max_iterations = 30;     // 0: no refinement, the initial transform is returned
  double tolerance = 1e-6;     // relative change of the inlier RMSE that counts as converged
  bool estimate_scale = false; // false: the refinement is rigid (the initial scale is kept)
  // Throws InvalidSetting naming "icp_threshold", "icp_iterations" or "icp_tolerance".
  void check() const;
};

struct IcpResult {
  Similarity3d target_from_source;   // the refined transform (initial * refinements)
  int iterations = 0;                // refits done
  bool converged = false;            // stopped by the tolerance test, not the iteration count
  size_t inliers = 0;                // pairs within max_distance at the final transform
  double inlier_rmse = 0;            // their RMS distance, target units
  double initial_inlier_fraction = 0, final_inlier_fraction = 0;  // inliers / source points
};

// Throws r3::Error on an empty or non-finite cloud; a refit with fewer than 3
// inliers stops the iterations (the last transform is kept, converged = false).
IcpResult icp_point_to_point(std::span<const Eigen::Vector3f> source, std::span<const Eigen::Vector3f> target,
                             const Similarity3d& initial_target_from_source, const IcpOptions& options);

}  // namespace r3
