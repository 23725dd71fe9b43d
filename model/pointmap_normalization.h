#pragma once
// Regist3R.inference normalisation of the reference pointmap (spec §5.4) and
// the confidence fed back to the next level (spec §5.5).
//   m = mean over ALL H*W pixels of P (no mask, no weights), per sample
//   s = mean over pixels of ||P - m||
//   P_n = (P - m) / (s + 1e-8)          (normalize)
//   out = P_pred * s + m                (denormalize; no 1e-8 here)
// Sums run in double (the reference reduces in float32 on the GPU), results
// are float32.
#include <span>
#include <vector>

#include <Eigen/Core>

namespace r3 {

struct PointmapNormalization {
  Eigen::Vector3f mean = Eigen::Vector3f::Zero();   // m, world units
  float scale = 1;                                  // s, world units (mean distance to m)
};

// Statistics of one sample's pointmap ([H*W*3]). Throws r3::Error when empty,
// not a multiple of 3, or non-finite (a NaN would silently poison the batch).
PointmapNormalization compute_pointmap_normalization(std::span<const float> xyz);

// out = (in - m) / (s + 1e-8); `out` may alias `in`; sizes must match.
void normalize_pointmap(std::span<const float> xyz, const PointmapNormalization& norm, std::span<float> out);
// out = in * s + m
void denormalize_pointmap(std::span<const float> xyz, const PointmapNormalization& norm, std::span<float> out);

// Batched over B samples laid out back to back ([B*H*W*3]); one
// normalisation per sample.
std::vector<PointmapNormalization> normalize_pointmaps(std::span<const float> xyz, int batch, std::span<float> out);
void denormalize_pointmaps(std::span<const float> xyz, std::span<const PointmapNormalization> norms,
                           std::span<float> out);

// c / (1 + c) for the raw head confidence c (>= 1), element-wise; `out` may alias `conf`.
void confidence_feedback(std::span<const float> conf, std::span<float> out);
std::vector<float> confidence_feedback(std::span<const float> conf);

}  // namespace r3
