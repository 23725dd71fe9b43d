#pragma once
// The whole evaluation of `regist3r eval`: images matched by name, relative
// pose metrics over all pairs (pose_metrics.h), the ATE after the camera-centre
// similarity, and, when both sides have points, Acc / Comp after that
// similarity refined by point-to-point ICP on voxel-downsampled clouds.
// The report prints as a table and as JSON (every metric with its definition).
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "pipeline/evaluation/evaluation_inputs.h"
#include "pipeline/evaluation/image_matching.h"
#include "pipeline/evaluation/pointcloud_metrics.h"
#include "pipeline/evaluation/pose_metrics.h"
#include "pipeline/geometry/icp.h"

namespace r3 {

struct EvaluationOptions {
  double min_conf = 6.0;         // raw confidence threshold for our pointmaps (the reconstruct default)
  // Voxel edge for downsampling both clouds, ground-truth units; 0 = automatic
  // (the ground-truth cloud's bounding-box diagonal / 500); < 0 = no downsampling.
  double voxel_size = 0;
  double icp_threshold = 0;      // ground-truth units; 0 = automatic (the diagonal / 50)
  int icp_iterations = 30;       // 0: the camera alignment alone
  double icp_tolerance = 1e-6;   // relative change of the inlier RMSE that stops ICP
  int depth_stride = 2;          // 7-Scenes: every k-th depth pixel along each axis
  // Throws InvalidSetting naming "min_conf", "icp_iterations", "icp_tolerance", "depth_stride".
  void check() const;
};

struct CloudEvaluation {
  std::string skipped;            // why Acc / Comp were not computed; empty: they were
  std::string pred_source, gt_source;
  size_t pred_points_raw = 0, gt_points_raw = 0;  // before downsampling
  double voxel_size = 0;          // used (0: none)
  double gt_diagonal = 0;         // bounding-box diagonal of the ground-truth cloud
  Similarity3d camera_alignment;  // gt_from_pred from the camera centres
  IcpOptions icp_options;
  IcpResult icp;                  // refinement of camera_alignment
  PointCloudMetrics metrics;      // on the downsampled clouds, after icp.target_from_source
  double seconds = 0;
};

struct EvaluationReport {
  std::string pred_path, pred_format, gt_path, gt_format;
  size_t pred_images = 0, gt_images = 0;
  MatchedImages matching;
  PoseMetrics pose;
  std::optional<AbsoluteTrajectoryError> ate;
  std::string ate_skipped;        // why not (fewer than 2 valid cameras)
  CloudEvaluation cloud;
};

EvaluationReport evaluate(const Prediction& pred, const GroundTruth& gt, const EvaluationOptions& options);

// Every metric with its definition, the counts, the matching and the alignments.
nlohmann::ordered_json report_json(const EvaluationReport& report, const EvaluationOptions& options);
// The human-readable table of `regist3r eval`.
std::string report_table(const EvaluationReport& report, const EvaluationOptions& options);

// The definition strings of the README and the JSON, by metric name
// ("RRA@5", ..., "mAA@30", "ATE", "accuracy", "accuracy_median", ...).
std::string metric_definition(const std::string& name);

}  // namespace r3
