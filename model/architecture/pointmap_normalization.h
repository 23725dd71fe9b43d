#pragma once
// The normalisation Regist3R.inference applies to the reference pointmap
// before each step, and the confidence fed back to the next tree level.
//   m = mean over ALL H*W pixels of P (no mask, no weights), per sample
//   s = mean over pixels of ||P - m||
//   P_n = (P - m) / (s + 1e-8)          (normalize)
//   out = P_pred * s + m                (denormalize; no 1e-8 here)
// m is the float32 sum divided by H*W, summed in the order of PyTorch's CPU
// kernel (strided_sum_float32), because its last bit can decide the result:
// when a pointmap's spread is only a few thousand float steps of its
// coordinates (the random tiny networks of the golden pipeline collapse every
// pointmap towards one point, deeper levels more), P - m is exact and a
// one-ulp change of m shifts every normalised point coherently. In the golden
// pipeline_tiny case (MST, depth 3) the correctly rounded m, one ulp away in
// two channels, moves the child's confidence by 1.2e-5 (2.4e-3 of its
// spread); in this order every step fed the official parent reproduces the
// official child to 4e-8. s is summed in double (its last bit changes nothing
// measurable there; PyTorch sums it vectorised, in an order that depends on
// the CPU). Results are float32.
#include <span>
#include <vector>

#include <Eigen/Core>

namespace r3 {

struct PointmapNormalization {
  Eigen::Vector3f mean = Eigen::Vector3f::Zero();   // m, world units
  float scale = 1;                                  // s, world units (mean distance to m)
};

// Sum of data[0], data[stride], ..., data[(n-1)*stride] with float32
// additions in the order of PyTorch's CPU sum kernel for a strided row (the
// channel of a [B,H,W,3] pointmap viewed as [B,3,H,W], as Regist3R.inference
// reduces it): four interleaved lanes, each a multi-level cascade.
float strided_sum_float32(const float* data, size_t stride, size_t n);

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
