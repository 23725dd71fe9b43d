#include "pipeline/evaluation/pose_metrics.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"

namespace r3 {

namespace {
constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

// Angle between translation directions with sign ambiguity, degrees.
double translation_angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double na = a.norm(), nb = b.norm();
  if (!(na > 0) || !(nb > 0)) return 90.0;
  // atan2 form of acos(|cos|): accurate for tiny angles.
  const double c = std::abs(a.dot(b)) / (na * nb);
  const double s = a.cross(b).norm() / (na * nb);
  return std::atan2(s, c) * kRadToDeg;
}
}  // namespace

double rotation_angle_deg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  // Quaternion of the relative rotation; 2 atan2(|v|, |w|) is well conditioned near 0 and 180.
  Eigen::Quaterniond q(Eigen::Matrix3d(a.transpose() * b));
  q.normalize();
  return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w())) * kRadToDeg;
}

RelativePoseErrors relative_pose_errors(std::span<const Rigid3d> pred, std::span<const Rigid3d> gt,
                                        std::span<const bool> pred_valid) {
  if (pred.size() != gt.size())
    throw Error("relative_pose_errors: " + std::to_string(pred.size()) + " predicted vs " +
                std::to_string(gt.size()) + " ground-truth poses");
  if (!pred_valid.empty() && pred_valid.size() != pred.size())
    throw Error("relative_pose_errors: validity mask size " + std::to_string(pred_valid.size()));
  RelativePoseErrors e;
  const int n = int(pred.size());
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      e.first.push_back(i);
      e.second.push_back(j);
      // A non-finite pose is a failure too, never a NaN that slips through a comparison.
      auto ok = [&](int k) {
        return (pred_valid.empty() || pred_valid[size_t(k)]) && pred[size_t(k)].rotation.allFinite() &&
               pred[size_t(k)].translation.allFinite();
      };
      const bool valid = ok(i) && ok(j);
      if (!valid) {
        e.rotation_deg.push_back(180.0);
        e.translation_deg.push_back(180.0);
        ++e.num_failed;
        continue;
      }
      const Rigid3d rel_gt = gt[size_t(i)] * gt[size_t(j)].inverse();
      const Rigid3d rel_pred = pred[size_t(i)] * pred[size_t(j)].inverse();
      e.rotation_deg.push_back(rotation_angle_deg(rel_gt.rotation, rel_pred.rotation));
      e.translation_deg.push_back(translation_angle_deg(rel_gt.translation, rel_pred.translation));
    }
  }
  return e;
}

static double fraction_below(const std::vector<double>& v, double tau) {
  if (v.empty()) return 0;
  size_t k = 0;
  for (double x : v) k += x < tau;  // NaN counts as a failure
  return double(k) / double(v.size());
}

double relative_rotation_accuracy(const RelativePoseErrors& e, double tau_deg) {
  return fraction_below(e.rotation_deg, tau_deg);
}

double relative_translation_accuracy(const RelativePoseErrors& e, double tau_deg) {
  return fraction_below(e.translation_deg, tau_deg);
}

double mean_average_accuracy(const RelativePoseErrors& e, int max_threshold_deg) {
  if (e.size() == 0 || max_threshold_deg <= 0) return 0;
  double sum = 0;
  for (int t = 1; t <= max_threshold_deg; ++t) {
    size_t k = 0;
    for (size_t p = 0; p < e.size(); ++p) {
      const double r = e.rotation_deg[p], tr = e.translation_deg[p];
      const double m = (std::isnan(r) || std::isnan(tr)) ? INFINITY : std::max(r, tr);
      k += (t < max_threshold_deg) ? (m < t) : (m <= t);
    }
    sum += double(k) / double(e.size());
  }
  return sum / max_threshold_deg;
}

PoseMetrics compute_pose_metrics(std::span<const Rigid3d> pred, std::span<const Rigid3d> gt,
                                 std::span<const bool> pred_valid) {
  const RelativePoseErrors e = relative_pose_errors(pred, gt, pred_valid);
  PoseMetrics m;
  m.num_pairs = e.size();
  m.num_failed_pairs = e.num_failed;
  m.rra5 = relative_rotation_accuracy(e, 5);
  m.rra10 = relative_rotation_accuracy(e, 10);
  m.rra15 = relative_rotation_accuracy(e, 15);
  m.rra30 = relative_rotation_accuracy(e, 30);
  m.rta5 = relative_translation_accuracy(e, 5);
  m.rta10 = relative_translation_accuracy(e, 10);
  m.rta15 = relative_translation_accuracy(e, 15);
  m.rta30 = relative_translation_accuracy(e, 30);
  m.maa30 = mean_average_accuracy(e, 30);
  return m;
}

AbsoluteTrajectoryError absolute_trajectory_error(std::span<const Rigid3d> pred, std::span<const Rigid3d> gt,
                                                  std::span<const bool> pred_valid) {
  if (pred.size() != gt.size())
    throw Error("absolute_trajectory_error: " + std::to_string(pred.size()) + " predicted vs " +
                std::to_string(gt.size()) + " ground-truth poses");
  if (!pred_valid.empty() && pred_valid.size() != pred.size())
    throw Error("absolute_trajectory_error: validity mask size " + std::to_string(pred_valid.size()));
  AbsoluteTrajectoryError ate;
  std::vector<Eigen::Vector3d> src, dst;
  for (size_t i = 0; i < pred.size(); ++i) {
    const Eigen::Vector3d c = camera_center(pred[i]);
    if ((!pred_valid.empty() && !pred_valid[i]) || !c.allFinite() || !pred[i].rotation.allFinite()) {
      ++ate.num_invalid;
      continue;
    }
    src.push_back(c);
    dst.push_back(camera_center(gt[i]));
  }
  ate.num_cameras = src.size();
  if (src.size() < 2)
    throw Error("absolute_trajectory_error: " + std::to_string(src.size()) +
                " valid predicted camera(s); the alignment needs at least 2");
  ate.gt_from_pred = umeyama(src, dst);
  double sum = 0;
  for (size_t k = 0; k < src.size(); ++k) sum += (ate.gt_from_pred * src[k] - dst[k]).squaredNorm();
  ate.rmse = std::sqrt(sum / double(src.size()));
  return ate;
}

}  // namespace r3
