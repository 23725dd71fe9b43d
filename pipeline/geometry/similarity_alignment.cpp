#include "pipeline/geometry/similarity_alignment.h"

#include <cmath>
#include <string>

#include <Eigen/LU>
#include <Eigen/SVD>

#include "core/error.h"

namespace r3 {

Eigen::Matrix4d Similarity3d::matrix() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = scale * rotation;
  m.topRightCorner<3, 1>() = translation;
  return m;
}

Similarity3d Similarity3d::inverse() const {
  Similarity3d inv;
  inv.scale = 1.0 / scale;
  inv.rotation = rotation.transpose();
  inv.translation = -(inv.scale * (inv.rotation * translation));
  return inv;
}

namespace {

// Core solver over an accessor, so both input layouts share one implementation.
template <class GetSrc, class GetDst, class GetW>
Similarity3d solve(size_t n, GetSrc src, GetDst dst, GetW weight, const UmeyamaOptions& options) {
  if (n == 0) throw Error("umeyama: no points");
  double total = 0;
  Eigen::Vector3d mean_src = Eigen::Vector3d::Zero(), mean_dst = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const double w = weight(i);
    if (!std::isfinite(w) || w < 0) throw Error("umeyama: weight " + std::to_string(i) + " is " + std::to_string(w));
    const Eigen::Vector3d x = src(i), y = dst(i);
    if (!x.allFinite() || !y.allFinite()) throw Error("umeyama: point " + std::to_string(i) + " is not finite");
    total += w;
    mean_src += w * x;
    mean_dst += w * y;
  }
  if (!(total > 0)) throw Error("umeyama: total weight is zero");
  mean_src /= total;
  mean_dst /= total;

  // Sigma = (1/W) sum w (y - my)(x - mx)^T ; var_src = (1/W) sum w ||x - mx||^2
  Eigen::Matrix3d sigma = Eigen::Matrix3d::Zero();
  double var_src = 0;
  for (size_t i = 0; i < n; ++i) {
    const double w = weight(i);
    if (w == 0) continue;
    const Eigen::Vector3d xc = src(i) - mean_src, yc = dst(i) - mean_dst;
    sigma += w * yc * xc.transpose();
    var_src += w * xc.squaredNorm();
  }
  sigma /= total;
  var_src /= total;
  if (!(var_src > 0) || var_src < 1e-300) throw Error("umeyama: source points are all identical");

  Eigen::JacobiSVD<Eigen::Matrix3d> svd(sigma, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d& U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  const Eigen::Vector3d D = svd.singularValues();  // descending
  Eigen::Vector3d S(1, 1, 1);
  if (U.determinant() * V.determinant() < 0) S(2) = -1;  // reflection fix on the smallest singular value

  Similarity3d sim;
  sim.rotation = U * S.asDiagonal() * V.transpose();
  sim.scale = options.estimate_scale ? D.dot(S) / var_src : 1.0;
  sim.translation = mean_dst - sim.scale * (sim.rotation * mean_src);
  return sim;
}

}  // namespace

Similarity3d umeyama_weighted(std::span<const Eigen::Vector3d> src, std::span<const Eigen::Vector3d> dst,
                              std::span<const double> weights, const UmeyamaOptions& options) {
  if (src.size() != dst.size() || src.size() != weights.size())
    throw Error("umeyama: sizes differ (src " + std::to_string(src.size()) + ", dst " + std::to_string(dst.size()) +
                ", weights " + std::to_string(weights.size()) + ")");
  return solve(
      src.size(), [&](size_t i) { return src[i]; }, [&](size_t i) { return dst[i]; },
      [&](size_t i) { return weights[i]; }, options);
}

Similarity3d umeyama(std::span<const Eigen::Vector3d> src, std::span<const Eigen::Vector3d> dst,
                     const UmeyamaOptions& options) {
  if (src.size() != dst.size())
    throw Error("umeyama: sizes differ (src " + std::to_string(src.size()) + ", dst " + std::to_string(dst.size()) + ")");
  return solve(
      src.size(), [&](size_t i) { return src[i]; }, [&](size_t i) { return dst[i]; }, [](size_t) { return 1.0; },
      options);
}

Similarity3d umeyama_weighted(std::span<const float> src_xyz, std::span<const float> dst_xyz,
                              std::span<const float> weights, const UmeyamaOptions& options) {
  if (src_xyz.size() % 3 != 0 || src_xyz.size() != dst_xyz.size() ||
      (!weights.empty() && weights.size() * 3 != src_xyz.size()))
    throw Error("umeyama: sizes differ (src " + std::to_string(src_xyz.size()) + " floats, dst " +
                std::to_string(dst_xyz.size()) + " floats, weights " + std::to_string(weights.size()) + ")");
  auto get = [](std::span<const float> a, size_t i) {
    return Eigen::Vector3d(a[i * 3], a[i * 3 + 1], a[i * 3 + 2]);
  };
  return solve(
      src_xyz.size() / 3, [&](size_t i) { return get(src_xyz, i); }, [&](size_t i) { return get(dst_xyz, i); },
      [&](size_t i) { return weights.empty() ? 1.0 : double(weights[i]); }, options);
}

void apply_similarity(const Similarity3d& sim, std::span<float> xyz) {
  if (xyz.size() % 3 != 0) throw Error("apply_similarity: " + std::to_string(xyz.size()) + " floats is not xyz");
  for (size_t i = 0; i < xyz.size(); i += 3) {
    Eigen::Vector3d p = sim * Eigen::Vector3d(xyz[i], xyz[i + 1], xyz[i + 2]);
    xyz[i] = float(p.x());
    xyz[i + 1] = float(p.y());
    xyz[i + 2] = float(p.z());
  }
}

Similarity3d align_pair_to_world(std::span<const float> parent_pair_xyz, std::span<const float> parent_pair_conf,
                                 std::span<const float> parent_world_xyz, std::span<float> child_pair_xyz) {
  const Similarity3d sim = umeyama_weighted(parent_pair_xyz, parent_world_xyz, parent_pair_conf);
  apply_similarity(sim, child_pair_xyz);
  return sim;
}

}  // namespace r3
