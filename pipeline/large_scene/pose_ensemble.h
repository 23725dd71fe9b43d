#pragma once
// The K-root ensemble post-optimisation of Regist3R (paper appendix,
// "post-optimization"): K registrations of the same images from different
// roots, each with poses in its own world frame, fused into N global poses
// {R_i, t_i} (world_from_cam) and K sequence similarities {R'_k, t'_k, s_k}
// minimising
//   sum_{k,i} w_ki [ ||log(R_i^T R'_k R_ki)||^2 + ||t_i - (s_k R'_k t_ki + t'_k)||^2 ],
//   w_ki = exp(-decay d_ki / max d),
// d_ki the depth of image i in run k's tree (max over all runs and images),
// the gauge fixed by run 0 (the identity similarity).
//
// Alternating closed-form steps: each sequence's similarity given the global
// poses (weighted Umeyama on the camera centres; with fewer than 3 shared
// cameras or collinear ones the rotation is the weighted mean of R_i R_ki^T and
// the scale the least-squares one), then each image's pose given the sequences
// (the weighted geodesic mean of R'_k R_ki and the weighted mean of the mapped
// centres). Stops when a step no longer lowers the objective (the last step is
// kept only if it did not raise it) or at the iteration cap.
//
// A run that shares no posed image with run 0 and the runs placed so far
// (e.g. PnP failed for most of its images) cannot be placed: it is left out
// (`used` false) and its images take part only through the other runs.
#include <vector>

#include "pipeline/geometry/camera.h"
#include "pipeline/geometry/similarity_alignment.h"

namespace r3 {

// One registration's result: per image whether PnP gave a pose, the pose
// (world_from_cam in the run's world) and the image's depth in the run's tree.
struct EnsembleRun {
  std::vector<char> has_pose;
  std::vector<Rigid3d> world_from_cam;
  std::vector<int> depth;
};

struct PoseEnsembleOptions {
  int max_iterations = 100;
  double relative_tolerance = 1e-10;  // stop when a step lowers the objective by less than this fraction
  double depth_decay = 5.0;           // w = exp(-decay d / max d), the paper's 5
};

struct PoseEnsemble {
  std::vector<char> has_pose;              // posed in at least one run
  std::vector<Rigid3d> world_from_cam;     // the global poses (identity where !has_pose)
  std::vector<Similarity3d> world_from_run;  // per run: its world into the ensemble's; [0] the identity
  std::vector<char> used;                  // per run: placed (run 0 always); a run left out has the identity
  int iterations = 0;                      // alternations that were kept
  bool converged = false;                  // stopped by the tolerance, not the cap
  double initial_objective = 0;            // after the initialisation
  double objective = 0;                    // at the returned solution
};

// The weight of an image at `depth` in a forest whose deepest node is at `max_depth`.
double ensemble_weight(int depth, int max_depth, double decay);

// Throws r3::Error when there are no runs, the runs disagree on the image count,
// or a posed image has a negative depth or a non-finite pose. One run: its poses returned unchanged (the identity similarity, 0 iterations).
PoseEnsemble solve_pose_ensemble(const std::vector<EnsembleRun>& runs, const PoseEnsembleOptions& options = {});

// The objective at given global poses and similarities (only terms where both
// the run and the global pose exist, and only the runs `used` marks; empty: all).
double pose_ensemble_objective(const std::vector<EnsembleRun>& runs, const std::vector<char>& has_pose,
                               const std::vector<Rigid3d>& world_from_cam,
                               const std::vector<Similarity3d>& world_from_run, const PoseEnsembleOptions& options = {},
                               const std::vector<char>& used = {});

}  // namespace r3
