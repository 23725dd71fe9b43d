#include "pipeline/evaluation/evaluation.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <span>
#include <sstream>

#include "core/error.h"
#include "core/invalid_setting.h"
#include "pipeline/evaluation/seven_scenes_reader.h"
#include "pipeline/geometry/voxel_downsample.h"

namespace r3 {

void EvaluationOptions::check() const {
  if (!std::isfinite(min_conf)) throw InvalidSetting("min_conf", "the confidence threshold must be a number");
  if (!std::isfinite(voxel_size)) throw InvalidSetting("voxel_size", "the voxel size must be a number");
  if (!(icp_threshold >= 0) || !std::isfinite(icp_threshold))
    throw InvalidSetting("icp_threshold", "the ICP distance threshold must be >= 0 (0: automatic)");
  if (icp_iterations < 0) throw InvalidSetting("icp_iterations", "the ICP iteration count must be >= 0");
  if (!(icp_tolerance >= 0) || !std::isfinite(icp_tolerance))
    throw InvalidSetting("icp_tolerance", "the ICP tolerance must be >= 0");
  if (depth_stride < 1) throw InvalidSetting("depth_stride", "the depth pixel stride must be >= 1");
}

std::string metric_definition(const std::string& name) {
  static const std::map<std::string, std::string> defs = [] {
    std::map<std::string, std::string> d;
    const std::string rel =
        "over all unordered pairs (i, j) of evaluated images, relative pose E_i E_j^-1 from the world-to-camera "
        "extrinsics E of prediction and ground truth; ";
    const std::string rot = "rotation error = angle of R_gt^T R_pred in degrees";
    const std::string tra =
        "translation error = angle between the relative translations in degrees, sign-agnostic (min(theta, "
        "180 - theta)); a zero-length translation gives 90";
    const std::string fail = "; a pair with a missing or failed prediction has both errors 180";
    for (int tau : {5, 10, 15, 30}) {
      d["RRA@" + std::to_string(tau)] =
          "fraction of pairs with rotation error < " + std::to_string(tau) + " deg; " + rel + rot + fail;
      d["RTA@" + std::to_string(tau)] =
          "fraction of pairs with translation error < " + std::to_string(tau) + " deg; " + rel + tra + fail;
    }
    d["mAA@30"] =
        "mean over thresholds t = 1, 2, ..., 30 deg of the fraction of pairs whose larger error max(rotation, "
        "translation) is < t (<= 30 for the last: a cumulative histogram of 1-degree bins); " + rel + rot + "; " +
        tra + fail;
    d["ATE"] =
        "RMSE of the camera centres after the similarity (Umeyama with scale) that best maps the valid predicted "
        "centres onto the ground-truth ones, ground-truth units; missing or failed predictions are not in the "
        "RMSE and are counted in num_missing";
    const std::string align =
        "after the camera-centre similarity refined by point-to-point ICP, both clouds voxel-downsampled";
    d["accuracy"] = "mean distance from each predicted point to its nearest ground-truth point, ground-truth units, " + align;
    d["accuracy_median"] = "median of the same distances";
    d["completion"] = "mean distance from each ground-truth point to its nearest predicted point, ground-truth units, " + align;
    d["completion_median"] = "median of the same distances";
    d["chamfer"] = "(accuracy + completion) / 2";
    return d;
  }();
  const auto it = defs.find(name);
  if (it == defs.end()) throw Error("metric_definition: unknown metric " + name);
  return it->second;
}

namespace {

double bbox_diagonal(const std::vector<Eigen::Vector3f>& pts) {
  Eigen::Vector3f lo = pts[0], hi = pts[0];
  for (const auto& p : pts) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return double((hi - lo).norm());
}

void evaluate_cloud(const Prediction& pred, const GroundTruth& gt, const EvaluationOptions& opt,
                    EvaluationReport& r) {
  CloudEvaluation& c = r.cloud;
  const auto t0 = std::chrono::steady_clock::now();
  c.pred_source = pred.cloud.description;
  c.gt_source = gt.cloud.description;
  if (pred.cloud.description.empty()) {
    c.skipped = "the prediction has no point cloud";
    return;
  }
  if (gt.cloud.description.empty()) {
    c.skipped = "the ground truth has no reference cloud (give one with --points)";
    return;
  }
  if (!r.ate) {
    c.skipped = "no camera alignment (" + r.ate_skipped + ")";
    return;
  }
  if (r.ate->num_cameras < 3) {
    c.skipped = "the camera alignment needs at least 3 valid cameras (a rotation about the baseline of 2 is free)";
    return;
  }
  std::vector<Eigen::Vector3f> gt_points = gt.cloud.points;
  if (gt.cloud.depth_frames) {
    std::vector<PosedImage> frames;
    for (size_t g : r.matching.gt_index) frames.push_back(gt.cameras.images[g]);
    gt_points = seven_scenes_depth_cloud(frames, opt.depth_stride);
  }
  if (pred.cloud.points.empty()) {
    c.skipped = "the prediction's cloud is empty (" + pred.cloud.description + ")";
    return;
  }
  if (gt_points.empty()) {
    c.skipped = "the ground-truth cloud is empty (" + gt.cloud.description + ")";
    return;
  }
  c.pred_points_raw = pred.cloud.points.size();
  c.gt_points_raw = gt_points.size();
  for (size_t i = 0; i < gt_points.size(); ++i)
    if (!gt_points[i].allFinite()) throw Error(gt.cloud.description + ": point " + std::to_string(i) + " is not finite");
  c.gt_diagonal = bbox_diagonal(gt_points);
  if (!(c.gt_diagonal > 0)) {
    c.skipped = "the ground-truth cloud has no extent (all its points are equal)";
    return;
  }
  c.voxel_size = opt.voxel_size < 0 ? 0 : opt.voxel_size > 0 ? opt.voxel_size : c.gt_diagonal / 500;
  c.camera_alignment = r.ate->gt_from_pred;
  // The prediction in the ground-truth frame, so that one voxel size fits both.
  std::vector<Eigen::Vector3f> pred_points(pred.cloud.points.size());
  for (size_t i = 0; i < pred_points.size(); ++i)
    pred_points[i] = (c.camera_alignment * pred.cloud.points[i].cast<double>()).cast<float>();
  if (c.voxel_size > 0) {
    pred_points = voxel_downsample(pred_points, c.voxel_size);
    gt_points = voxel_downsample(gt_points, c.voxel_size);
  }
  c.icp_options.max_distance = opt.icp_threshold > 0 ? opt.icp_threshold : c.gt_diagonal / 50;
  c.icp_options.max_iterations = opt.icp_iterations;
  c.icp_options.tolerance = opt.icp_tolerance;
  c.icp_options.estimate_scale = false;
  c.icp = icp_point_to_point(pred_points, gt_points, Similarity3d{}, c.icp_options);
  for (auto& p : pred_points) p = (c.icp.target_from_source * p.cast<double>()).cast<float>();
  // Report the whole transform: refinement after the camera alignment.
  const Similarity3d& d = c.icp.target_from_source;
  Similarity3d total;
  total.scale = d.scale * c.camera_alignment.scale;
  total.rotation = d.rotation * c.camera_alignment.rotation;
  total.translation = d.scale * (d.rotation * c.camera_alignment.translation) + d.translation;
  c.icp.target_from_source = total;
  c.metrics = accuracy_completion(pred_points, gt_points);
  c.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

EvaluationReport evaluate(const Prediction& pred, const GroundTruth& gt, const EvaluationOptions& opt) {
  opt.check();
  EvaluationReport r;
  r.pred_path = pred.cameras.path;
  r.pred_format = pred.cameras.format;
  r.gt_path = gt.cameras.path;
  r.gt_format = gt.cameras.format;
  r.pred_images = pred.cameras.images.size();
  r.gt_images = gt.cameras.images.size();
  r.matching = match_images(pred.cameras, gt.cameras);
  std::vector<bool> valid_vec = r.matching.pred_valid;
  std::unique_ptr<bool[]> valid(new bool[valid_vec.size()]);
  for (size_t i = 0; i < valid_vec.size(); ++i) valid[i] = valid_vec[i];
  const std::span<const bool> mask(valid.get(), valid_vec.size());
  r.pose = compute_pose_metrics(r.matching.pred_cam_from_world, r.matching.gt_cam_from_world, mask);
  try {
    r.ate = absolute_trajectory_error(r.matching.pred_cam_from_world, r.matching.gt_cam_from_world, mask);
  } catch (const Error& e) {
    r.ate_skipped = e.what();
  }
  evaluate_cloud(pred, gt, opt, r);
  return r;
}

namespace {

nlohmann::ordered_json similarity_json(const Similarity3d& s) {
  nlohmann::ordered_json j;
  j["scale"] = s.scale;
  nlohmann::ordered_json rot = nlohmann::ordered_json::array();
  for (int r = 0; r < 3; ++r) rot.push_back({s.rotation(r, 0), s.rotation(r, 1), s.rotation(r, 2)});
  j["rotation"] = rot;
  j["translation"] = {s.translation[0], s.translation[1], s.translation[2]};
  j["convention"] = "x_gt = scale * rotation * x_pred + translation";
  return j;
}

nlohmann::ordered_json metric(const std::string& name, double value) {
  return {{"value", value}, {"definition", metric_definition(name)}};
}

}  // namespace

nlohmann::ordered_json report_json(const EvaluationReport& r, const EvaluationOptions& opt) {
  nlohmann::ordered_json j;
  j["prediction"] = {{"path", r.pred_path}, {"format", r.pred_format}, {"images", r.pred_images}};
  j["ground_truth"] = {{"path", r.gt_path}, {"format", r.gt_format}, {"images", r.gt_images}};
  const MatchedImages& m = r.matching;
  j["matching"] = {{"rule", "file-name stem, case-insensitive"},
                   {"evaluated", m.names.size()},
                   {"valid_predictions", m.num_valid()},
                   {"missing_predictions", m.missing},
                   {"failed_predictions", m.failed},
                   {"unmatched_ground_truth", m.unmatched_gt},
                   {"unmatched_prediction", m.unmatched_pred}};
  nlohmann::ordered_json pose;
  pose["num_pairs"] = r.pose.num_pairs;
  pose["num_failed_pairs"] = r.pose.num_failed_pairs;
  pose["RRA@5"] = metric("RRA@5", r.pose.rra5);
  pose["RRA@10"] = metric("RRA@10", r.pose.rra10);
  pose["RRA@15"] = metric("RRA@15", r.pose.rra15);
  pose["RRA@30"] = metric("RRA@30", r.pose.rra30);
  pose["RTA@5"] = metric("RTA@5", r.pose.rta5);
  pose["RTA@10"] = metric("RTA@10", r.pose.rta10);
  pose["RTA@15"] = metric("RTA@15", r.pose.rta15);
  pose["RTA@30"] = metric("RTA@30", r.pose.rta30);
  pose["mAA@30"] = metric("mAA@30", r.pose.maa30);
  j["pose"] = pose;
  if (r.ate) {
    nlohmann::ordered_json a = metric("ATE", r.ate->rmse);
    a["num_cameras"] = r.ate->num_cameras;
    a["num_missing"] = r.ate->num_invalid;
    a["alignment"] = similarity_json(r.ate->gt_from_pred);
    j["ATE"] = a;
  } else {
    j["ATE"] = {{"value", nullptr}, {"definition", metric_definition("ATE")}, {"skipped", r.ate_skipped}};
  }
  const CloudEvaluation& c = r.cloud;
  nlohmann::ordered_json pc;
  pc["prediction_source"] = c.pred_source;
  pc["ground_truth_source"] = c.gt_source;
  if (!c.skipped.empty()) {
    pc["skipped"] = c.skipped;
  } else {
    pc["prediction_points_raw"] = c.pred_points_raw;
    pc["ground_truth_points_raw"] = c.gt_points_raw;
    pc["prediction_points"] = c.metrics.num_pred;
    pc["ground_truth_points"] = c.metrics.num_gt;
    pc["voxel_size"] = c.voxel_size;
    pc["ground_truth_diagonal"] = c.gt_diagonal;
    if (r.gt_format == "7scenes") pc["depth_stride"] = opt.depth_stride;
    pc["camera_alignment"] = similarity_json(c.camera_alignment);
    pc["icp"] = {{"kind", "point-to-point, rigid (the camera alignment's scale kept), nearest neighbours by k-d tree"},
                 {"distance_threshold", c.icp_options.max_distance},
                 {"max_iterations", c.icp_options.max_iterations},
                 {"tolerance", c.icp_options.tolerance},
                 {"convergence_test", "inlier count unchanged and |rmse_prev - rmse| <= tolerance * rmse"},
                 {"iterations", c.icp.iterations},
                 {"converged", c.icp.converged},
                 {"inliers", c.icp.inliers},
                 {"inlier_rmse", c.icp.inlier_rmse},
                 {"initial_inlier_fraction", c.icp.initial_inlier_fraction},
                 {"final_inlier_fraction", c.icp.final_inlier_fraction}};
    pc["alignment"] = similarity_json(c.icp.target_from_source);
    pc["accuracy"] = metric("accuracy", c.metrics.accuracy);
    pc["accuracy_median"] = metric("accuracy_median", c.metrics.accuracy_median);
    pc["completion"] = metric("completion", c.metrics.completion);
    pc["completion_median"] = metric("completion_median", c.metrics.completion_median);
    pc["chamfer"] = metric("chamfer", c.metrics.chamfer);
    pc["seconds"] = c.seconds;
  }
  j["point_cloud"] = pc;
  return j;
}

std::string report_table(const EvaluationReport& r, const EvaluationOptions& opt) {
  std::ostringstream o;
  char buf[512];
  auto line = [&](const char* fmt, auto... args) {
    std::snprintf(buf, sizeof buf, fmt, args...);
    o << buf << '\n';
  };
  auto names = [](const std::vector<std::string>& v) {
    std::string s;
    for (size_t i = 0; i < v.size() && i < 8; ++i) s += (i ? ", " : "") + v[i];
    if (v.size() > 8) s += ", ... (" + std::to_string(v.size() - 8) + " more)";
    return s;
  };
  const MatchedImages& m = r.matching;
  line("prediction    %s (%s, %zu images)", r.pred_path.c_str(), r.pred_format.c_str(), r.pred_images);
  line("ground truth  %s (%s, %zu images)", r.gt_path.c_str(), r.gt_format.c_str(), r.gt_images);
  line("evaluated     %zu images (matched by file-name stem, case-insensitive), %zu with a predicted pose",
       m.names.size(), m.num_valid());
  if (!m.missing.empty())
    line("  missing in the prediction (failures in every metric): %zu: %s", m.missing.size(), names(m.missing).c_str());
  if (!m.failed.empty())
    line("  without a predicted pose (failures in every metric): %zu: %s", m.failed.size(), names(m.failed).c_str());
  if (!m.unmatched_gt.empty())
    line("  ground truth not among the prediction's inputs (not evaluated): %zu: %s", m.unmatched_gt.size(),
         names(m.unmatched_gt).c_str());
  if (!m.unmatched_pred.empty())
    line("  prediction without ground truth (not evaluated): %zu: %s", m.unmatched_pred.size(),
         names(m.unmatched_pred).c_str());
  o << '\n';
  line("relative poses: %zu pairs, %zu with a failed prediction", r.pose.num_pairs, r.pose.num_failed_pairs);
  line("  %-8s %8s %8s %8s %8s", "", "@5", "@10", "@15", "@30");
  line("  %-8s %8.4f %8.4f %8.4f %8.4f", "RRA", r.pose.rra5, r.pose.rra10, r.pose.rra15, r.pose.rra30);
  line("  %-8s %8.4f %8.4f %8.4f %8.4f", "RTA", r.pose.rta5, r.pose.rta10, r.pose.rta15, r.pose.rta30);
  line("  %-8s %8.4f", "mAA@30", r.pose.maa30);
  if (r.ate)
    line("ATE           %.6g (ground-truth units; %zu cameras, %zu missing; alignment scale %.6g)", r.ate->rmse,
         r.ate->num_cameras, r.ate->num_invalid, r.ate->gt_from_pred.scale);
  else
    line("ATE           not computed: %s", r.ate_skipped.c_str());
  o << '\n';
  const CloudEvaluation& c = r.cloud;
  if (!c.skipped.empty()) {
    line("point clouds: not compared: %s", c.skipped.c_str());
  } else {
    line("point clouds: prediction %s", c.pred_source.c_str());
    line("              ground truth %s", c.gt_source.c_str());
    if (c.voxel_size > 0)
      line("  voxel %.6g (ground-truth units): prediction %zu -> %zu points, ground truth %zu -> %zu points",
           c.voxel_size, c.pred_points_raw, c.metrics.num_pred, c.gt_points_raw, c.metrics.num_gt);
    else
      line("  no downsampling: prediction %zu points, ground truth %zu points", c.metrics.num_pred, c.metrics.num_gt);
    line("  ICP point-to-point (rigid): threshold %.6g, at most %d iterations, tolerance %.3g: %d iterations, %s, "
         "inliers %.1f%% -> %.1f%%, inlier RMSE %.6g",
         c.icp_options.max_distance, c.icp_options.max_iterations, c.icp_options.tolerance, c.icp.iterations,
         c.icp.converged ? "converged" : "not converged", 100 * c.icp.initial_inlier_fraction,
         100 * c.icp.final_inlier_fraction, c.icp.inlier_rmse);
    line("  %-12s %12s %12s", "", "mean", "median");
    line("  %-12s %12.6g %12.6g", "Acc", c.metrics.accuracy, c.metrics.accuracy_median);
    line("  %-12s %12.6g %12.6g", "Comp", c.metrics.completion, c.metrics.completion_median);
    line("  %-12s %12.6g", "Chamfer", c.metrics.chamfer);
    line("  (%.2f s)", c.seconds);
  }
  (void)opt;
  return o.str();
}

}  // namespace r3
