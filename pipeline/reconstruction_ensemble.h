#pragma once
// The K-root ensemble (paper appendix, "post-optimization"): K registrations of
// the same encoded images from K roots (the K-medoids of D = 1 - affinity,
// FasterPAM), each down its own tree, PnP in each, and the poses fused by
// pose_ensemble.h. The output pointmap of an image is the one from the run
// where it sits shallowest, mapped into the ensemble's world by that run's
// similarity; the poses are the ensemble's. The world is run 0's root camera
// frame (the gauge).
#include <vector>

#include <Eigen/Core>

#include "pipeline/pointmap_registrar.h"
#include "pipeline/reconstruction.h"

namespace r3 {

// The K roots: select_root for K = 1 (the usual root), else the FasterPAM
// medoids of 1 - affinity (in the trees' arithmetic, `precision`) from the seed,
// ordered by descending affinity column sum (ties by index), so run 0 is the
// most central. Throws InvalidSetting of "ensemble" when K exceeds the images.
std::vector<int> ensemble_roots(const Eigen::MatrixXd& affinity, int k, uint64_t seed,
                                DistancePrecision precision = DistancePrecision::Float32);

// Fills rec.tree (run 0's), forest, world_image, pts3d, conf, focal, poses and
// ensemble from rec.images and rec.affinity. Stages: "ensemble roots", the
// registrar's for each run, "PnP", "ensemble".
void reconstruct_ensemble(Reconstruction& rec, PointmapRegistrar& registrar, const ReconstructionOptions& options,
                          Progress& progress);

}  // namespace r3
