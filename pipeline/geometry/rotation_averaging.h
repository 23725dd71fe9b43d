#pragma once
// Rotations on SO(3): the exponential and logarithm maps and the weighted
// geodesic L2 mean (Karcher mean), argmin_R sum_k w_k ||log(R^T Q_k)||^2.
#include <span>

#include <Eigen/Core>

namespace r3 {

// Rotation vector (axis * angle, angle in [0, pi]) of a rotation matrix.
Eigen::Vector3d so3_log(const Eigen::Matrix3d& rotation);
Eigen::Matrix3d so3_exp(const Eigen::Vector3d& rotation_vector);

// The nearest rotation (Frobenius) to a 3x3 matrix: U diag(1,1,det(UV^T)) V^T.
Eigen::Matrix3d project_to_rotation(const Eigen::Matrix3d& m);

struct RotationMeanOptions {
  int max_iterations = 50;
  double tolerance = 1e-13;  // radians: stop when the Gauss-Newton step is smaller
};

// The weighted geodesic mean: started at the chordal mean (the projection of
// sum w_k Q_k), then Gauss-Newton steps R <- R exp(sum w_k log(R^T Q_k) / sum w_k)
// (the minimiser is unique when the rotations lie within a ball of radius
// pi/2). One rotation with positive weight is returned exactly. Throws r3::Error
// on a size mismatch, no rotations, negative or non-finite weights or a zero total.
Eigen::Matrix3d weighted_rotation_mean(std::span<const Eigen::Matrix3d> rotations, std::span<const double> weights,
                                       const RotationMeanOptions& options = {});

// sum_k w_k ||log(R^T Q_k)||^2: the cost the mean minimises.
double rotation_mean_cost(const Eigen::Matrix3d& r, std::span<const Eigen::Matrix3d> rotations,
                          std::span<const double> weights);

}  // namespace r3
