#pragma once
// Point-cloud Accuracy / Completion (the DUSt3R / Spann3R-style definitions):
//   Accuracy   = mean over predicted points of the distance to the nearest
//                ground-truth point   (pred -> gt)
//   Completion = mean over ground-truth points of the distance to the nearest
//                predicted point      (gt -> pred)
//   Chamfer    = (Accuracy + Completion) / 2
// plus the medians. Distances are in ground-truth units, measured after the
// prediction has been brought into the ground-truth frame: the caller aligns
// with one of the helpers below (Umeyama on camera centres or on points) and
// applies it (apply_similarity) before calling accuracy_completion.
#include <span>

#include <Eigen/Core>

#include "pipeline/geometry/camera.h"
#include "pipeline/geometry/similarity_alignment.h"

namespace r3 {

struct PointCloudMetrics {
  double accuracy = 0, accuracy_median = 0;       // gt units
  double completion = 0, completion_median = 0;   // gt units
  double chamfer = 0;
  size_t num_pred = 0, num_gt = 0;
};

// Exact nearest neighbours (kd-tree), queries on all cores. Throws r3::Error
// when a cloud is empty or has non-finite points.
PointCloudMetrics accuracy_completion(std::span<const Eigen::Vector3f> pred, std::span<const Eigen::Vector3f> gt);

// gt ≈ sim * pred from camera centres (world_from_cam translations); needs >= 3
// non-collinear centres for a unique rotation (2 give a rotation about the baseline).
Similarity3d align_camera_centers(std::span<const Rigid3d> pred_cam_from_world,
                                  std::span<const Rigid3d> gt_cam_from_world);
// gt ≈ sim * pred from corresponding points (e.g. pointmaps pixel by pixel).
Similarity3d align_points(std::span<const Eigen::Vector3f> pred, std::span<const Eigen::Vector3f> gt);

}  // namespace r3
