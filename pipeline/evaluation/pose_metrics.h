#pragma once
// Relative pose metrics, the common PoseDiffusion / VGGSfM definitions
// (the official Regist3R repository ships no evaluation code).
//
// For every unordered pair i < j of images, with E = cam_from_world (the
// world-to-camera extrinsic):
//   relative pose   E_ij = E_i * E_j^-1   (cam_i_from_cam_j, the definition of
//                   issue #11; PoseDiffusion's inverse(se3_i) @ se3_j is the
//                   other order, E_j E_i^-1, which gives the same rotation
//                   errors and translation errors measured in camera j's frame)
//   rotation error  angle of R_ij_gt^T * R_ij_pred, degrees in [0, 180]
//   translation err angle between t_ij_gt and t_ij_pred, degrees; with the
//                   reference's sign ambiguity (acos |cos|, so in [0, 90]);
//                   a zero-length translation gives 90 (the reference's
//                   0/(0+eps) normalisation); a failed prediction (marked
//                   invalid, or a pose with a NaN or infinity) gives 180 for
//                   both errors.
// These are invariant to a similarity transform of the predicted world.
//   ATE     = RMSE of the camera centres after the similarity (Umeyama with
//             scale) that best maps the predicted centres onto the ground
//             truth, in ground-truth units (over the valid predictions).
//   RRA@tau = fraction of pairs with rotation error < tau
//   RTA@tau = fraction of pairs with translation error < tau
//   mAA(30) = mean over integer thresholds t = 1..30 of the fraction of pairs
//             with max(rot err, trans err) < t (<= 30 for the last, as
//             numpy.histogram's closed last bin in calculate_auc_np).
#include <span>
#include <vector>

#include "pipeline/geometry/camera.h"
#include "pipeline/geometry/similarity_alignment.h"

namespace r3 {

struct RelativePoseErrors {
  std::vector<int> first, second;        // pair (i, j), i < j, in lexicographic order
  std::vector<double> rotation_deg;
  std::vector<double> translation_deg;
  size_t num_failed = 0;                 // pairs with an invalid prediction
  size_t size() const { return rotation_deg.size(); }
};

// `pred_valid` (optional, empty = all valid) marks predictions that exist
// (e.g. PnP succeeded). Throws r3::Error when the sizes differ.
RelativePoseErrors relative_pose_errors(std::span<const Rigid3d> pred_cam_from_world,
                                        std::span<const Rigid3d> gt_cam_from_world,
                                        std::span<const bool> pred_valid = {});

double relative_rotation_accuracy(const RelativePoseErrors& e, double tau_deg);     // RRA@tau in [0,1]
double relative_translation_accuracy(const RelativePoseErrors& e, double tau_deg);  // RTA@tau in [0,1]
double mean_average_accuracy(const RelativePoseErrors& e, int max_threshold_deg = 30);  // mAA in [0,1]

// Geodesic angle between two rotations, degrees.
double rotation_angle_deg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b);

struct PoseMetrics {
  size_t num_pairs = 0;
  size_t num_failed_pairs = 0;   // pairs with an invalid prediction (errors set to 180)
  double rra5 = 0, rra10 = 0, rra15 = 0, rra30 = 0;
  double rta5 = 0, rta10 = 0, rta15 = 0, rta30 = 0;
  double maa30 = 0;
};
PoseMetrics compute_pose_metrics(std::span<const Rigid3d> pred_cam_from_world,
                                 std::span<const Rigid3d> gt_cam_from_world, std::span<const bool> pred_valid = {});

struct AbsoluteTrajectoryError {
  double rmse = 0;               // ground-truth units
  size_t num_cameras = 0;        // valid predictions used
  size_t num_invalid = 0;        // predictions left out (invalid or non-finite)
  Similarity3d gt_from_pred;     // the alignment of the centres
};
// Needs at least 2 valid cameras (3 non-collinear for a unique rotation; the
// RMSE is the same either way). Throws r3::Error otherwise, or on a size mismatch.
AbsoluteTrajectoryError absolute_trajectory_error(std::span<const Rigid3d> pred_cam_from_world,
                                                  std::span<const Rigid3d> gt_cam_from_world,
                                                  std::span<const bool> pred_valid = {});

}  // namespace r3
