#pragma once
// Similarity transform dst ≈ s * R * src + t (Umeyama 1991), weighted and
// unweighted, accumulated in double.
//
// Two differences from the official regist3r/utils.py procrustes_alignment,
// both deliberate:
// 1. Reflection: when det(U V^T) < 0 the official code flips the last row of
//    V^T for R but still uses sum(S) in the scale. The least-squares optimum
//    uses the corrected sum S1 + S2 - S3 (trace(D S) in Umeyama's notation);
//    we do that.
// 2. Application: infer_then_align applies
//    einsum('ij,bhwi->bhwj', R, X), i.e. R^T x, while the solver's model is
//    R x. We apply s * R * x + t (Similarity3d::operator*), the model that
//    was fitted.
#include <span>

#include <Eigen/Core>

namespace r3 {

struct Similarity3d {
  double scale = 1;                                     // dimensionless (dst units per src unit)
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();  // dst units
  Eigen::Vector3d operator*(const Eigen::Vector3d& src) const { return scale * (rotation * src) + translation; }
  Eigen::Matrix4d matrix() const;
  Similarity3d inverse() const;
};

struct UmeyamaOptions {
  bool estimate_scale = true;   // false: rigid (s = 1)
};

// Minimises sum_i w_i ||s R x_i + t - y_i||^2 over s > 0, R in SO(3), t.
// Throws r3::Error on size mismatch, negative/non-finite weights, zero total
// weight, non-finite points, or a degenerate source (all weighted points equal).
Similarity3d umeyama_weighted(std::span<const Eigen::Vector3d> src, std::span<const Eigen::Vector3d> dst,
                              std::span<const double> weights, const UmeyamaOptions& options = {});
Similarity3d umeyama(std::span<const Eigen::Vector3d> src, std::span<const Eigen::Vector3d> dst,
                     const UmeyamaOptions& options = {});

// Flat float xyz arrays ([N*3]) such as pointmaps; weights [N] (e.g. confidences).
// An empty `weights` means unweighted.
Similarity3d umeyama_weighted(std::span<const float> src_xyz, std::span<const float> dst_xyz,
                              std::span<const float> weights, const UmeyamaOptions& options = {});

// Applies s R x + t to a flat xyz array in place.
void apply_similarity(const Similarity3d& sim, std::span<float> xyz);

// One infer-then-align step (the DUSt3R-dagger baseline): DUSt3R on (parent,
// child) gives both pointmaps in the pair's frame; the similarity fitted from
// the parent's pair-frame pointmap to its world pointmap, weighted by the
// pair's parent confidence, is applied to the child's pair-frame pointmap,
// which is then in world coordinates. Returns the similarity.
Similarity3d align_pair_to_world(std::span<const float> parent_pair_xyz, std::span<const float> parent_pair_conf,
                                 std::span<const float> parent_world_xyz, std::span<float> child_pair_xyz);

}  // namespace r3
