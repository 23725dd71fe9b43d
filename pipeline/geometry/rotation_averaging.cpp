#include "pipeline/geometry/rotation_averaging.h"

#include <cmath>
#include <string>

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "core/error.h"

namespace r3 {

Eigen::Vector3d so3_log(const Eigen::Matrix3d& r) {
  // Through the unit quaternion, which stays accurate near 0 and near pi.
  Eigen::Quaterniond q(r);
  q.normalize();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d v = q.vec();
  const double s = v.norm();
  if (s < 1e-300) return Eigen::Vector3d::Zero();
  const double angle = 2.0 * std::atan2(s, q.w());
  return v * (angle / s);
}

Eigen::Matrix3d so3_exp(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-300) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

Eigen::Matrix3d project_to_rotation(const Eigen::Matrix3d& m) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * d * svd.matrixV().transpose();
}

double rotation_mean_cost(const Eigen::Matrix3d& r, std::span<const Eigen::Matrix3d> rotations,
                          std::span<const double> weights) {
  double cost = 0;
  for (size_t k = 0; k < rotations.size(); ++k) cost += weights[k] * so3_log(r.transpose() * rotations[k]).squaredNorm();
  return cost;
}

Eigen::Matrix3d weighted_rotation_mean(std::span<const Eigen::Matrix3d> rotations, std::span<const double> weights,
                                       const RotationMeanOptions& options) {
  if (rotations.size() != weights.size())
    throw Error("rotation mean: " + std::to_string(rotations.size()) + " rotations but " +
                std::to_string(weights.size()) + " weights");
  if (rotations.empty()) throw Error("rotation mean: no rotations");
  double total = 0;
  int positive = 0, last = -1;
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (size_t k = 0; k < weights.size(); ++k) {
    if (!std::isfinite(weights[k]) || weights[k] < 0)
      throw Error("rotation mean: weight " + std::to_string(k) + " is " + std::to_string(weights[k]));
    total += weights[k];
    sum += weights[k] * rotations[k];
    if (weights[k] > 0) {
      ++positive;
      last = int(k);
    }
  }
  if (!(total > 0)) throw Error("rotation mean: the total weight is zero");
  if (positive == 1) return rotations[size_t(last)];
  Eigen::Matrix3d r = project_to_rotation(sum);
  for (int it = 0; it < options.max_iterations; ++it) {
    Eigen::Vector3d step = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < rotations.size(); ++k)
      if (weights[k] > 0) step += weights[k] * so3_log(r.transpose() * rotations[k]);
    step /= total;
    r = r * so3_exp(step);
    if (step.norm() < options.tolerance) break;
  }
  return project_to_rotation(r);  // removes the drift of repeated products
}

}  // namespace r3
