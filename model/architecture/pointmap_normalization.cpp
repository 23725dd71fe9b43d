#include "model/architecture/pointmap_normalization.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"

namespace r3 {

namespace {
void check_xyz(std::span<const float> xyz, const char* what) {
  if (xyz.empty() || xyz.size() % 3 != 0)
    throw Error(std::string(what) + ": " + std::to_string(xyz.size()) + " floats is not a non-empty xyz pointmap");
}
}  // namespace

float strided_sum_float32(const float* data, size_t stride, size_t n) {
  // PyTorch's CPU sum of one strided float32 row (aten/src/ATen/native/cpu/
  // SumKernel.cpp: cascade_sum takes the scalar path for a non-unit stride, and
  // row_sum runs four interleaved accumulators, element i feeding lane i % 4).
  // Each lane is a cascade: `step` elements go into level 0, which is then
  // added into level 1 and cleared; level j is carried into level j + 1 only
  // when the rows so far are a multiple of step^(j+1). All additions are
  // float32, in this exact order (PyTorch sums in float for float tensors).
  constexpr int kLanes = 4, kLevels = 4;
  const size_t rows = n / kLanes;  // complete groups of four
  int ceil_log2 = 1;               // ceil(log2(rows)), 1 for rows <= 2 (PyTorch's CeilLog2)
  if (rows > 2) {
    ceil_log2 = 0;
    while ((size_t(1) << ceil_log2) < rows) ++ceil_log2;
  }
  const int power = std::max(4, ceil_log2 / kLevels);
  const size_t step = size_t(1) << power, mask = step - 1;
  float level[kLevels][kLanes] = {};
  auto at = [&](size_t row, int lane) { return data[(row * kLanes + size_t(lane)) * stride]; };
  size_t row = 0;
  while (row + step <= rows) {
    for (size_t k = 0; k < step; ++k, ++row)
      for (int l = 0; l < kLanes; ++l) level[0][l] += at(row, l);
    for (int j = 1; j < kLevels; ++j) {
      for (int l = 0; l < kLanes; ++l) {
        level[j][l] += level[j - 1][l];
        level[j - 1][l] = 0;
      }
      if ((row & (mask << (j * power))) != 0) break;
    }
  }
  for (; row < rows; ++row)
    for (int l = 0; l < kLanes; ++l) level[0][l] += at(row, l);
  for (int j = 1; j < kLevels; ++j)
    for (int l = 0; l < kLanes; ++l) level[0][l] += level[j][l];
  float sum = level[0][0];
  for (size_t i = rows * kLanes; i < n; ++i) sum += data[i * stride];  // the tail joins lane 0 first
  for (int l = 1; l < kLanes; ++l) sum += level[0][l];
  return sum;
}

PointmapNormalization compute_pointmap_normalization(std::span<const float> xyz) {
  check_xyz(xyz, "compute_pointmap_normalization");
  const size_t n = xyz.size() / 3;
  for (size_t i = 0; i < xyz.size(); ++i)
    if (!std::isfinite(xyz[i]))
      throw Error("compute_pointmap_normalization: non-finite point at pixel " + std::to_string(i / 3));
  // The mean is rounded exactly as the official float32 CPU run rounds it
  // (strided_sum_float32), not correctly rounded: see the header for why the
  // last bit matters.
  Eigen::Vector3f mean_f;
  for (int c = 0; c < 3; ++c) mean_f[c] = strided_sum_float32(xyz.data() + c, 3, n) / float(n);
  double dist = 0;
  for (size_t i = 0; i < n; ++i) {
    Eigen::Vector3d d(double(xyz[i * 3] - mean_f.x()), double(xyz[i * 3 + 1] - mean_f.y()),
                      double(xyz[i * 3 + 2] - mean_f.z()));
    dist += d.norm();
  }
  PointmapNormalization norm;
  norm.mean = mean_f;
  norm.scale = float(dist / double(n));
  return norm;
}

void normalize_pointmap(std::span<const float> xyz, const PointmapNormalization& norm, std::span<float> out) {
  check_xyz(xyz, "normalize_pointmap");
  if (out.size() != xyz.size()) throw Error("normalize_pointmap: output size " + std::to_string(out.size()) +
                                            " != input size " + std::to_string(xyz.size()));
  const float denom = norm.scale + 1e-8f;
  for (size_t i = 0; i < xyz.size(); ++i) out[i] = (xyz[i] - norm.mean[int(i % 3)]) / denom;
}

void denormalize_pointmap(std::span<const float> xyz, const PointmapNormalization& norm, std::span<float> out) {
  check_xyz(xyz, "denormalize_pointmap");
  if (out.size() != xyz.size()) throw Error("denormalize_pointmap: output size " + std::to_string(out.size()) +
                                            " != input size " + std::to_string(xyz.size()));
  for (size_t i = 0; i < xyz.size(); ++i) out[i] = xyz[i] * norm.scale + norm.mean[int(i % 3)];
}

std::vector<PointmapNormalization> normalize_pointmaps(std::span<const float> xyz, int batch, std::span<float> out) {
  if (batch <= 0 || xyz.size() % (size_t(batch) * 3) != 0)
    throw Error("normalize_pointmaps: " + std::to_string(xyz.size()) + " floats do not split into " +
                std::to_string(batch) + " xyz samples");
  if (out.size() != xyz.size()) throw Error("normalize_pointmaps: output size mismatch");
  const size_t per = xyz.size() / size_t(batch);
  std::vector<PointmapNormalization> norms;
  for (int b = 0; b < batch; ++b) {
    auto in_b = xyz.subspan(size_t(b) * per, per);
    norms.push_back(compute_pointmap_normalization(in_b));
    normalize_pointmap(in_b, norms.back(), out.subspan(size_t(b) * per, per));
  }
  return norms;
}

void denormalize_pointmaps(std::span<const float> xyz, std::span<const PointmapNormalization> norms,
                           std::span<float> out) {
  if (norms.empty() || xyz.size() % (norms.size() * 3) != 0)
    throw Error("denormalize_pointmaps: " + std::to_string(xyz.size()) + " floats do not split into " +
                std::to_string(norms.size()) + " xyz samples");
  if (out.size() != xyz.size()) throw Error("denormalize_pointmaps: output size mismatch");
  const size_t per = xyz.size() / norms.size();
  for (size_t b = 0; b < norms.size(); ++b)
    denormalize_pointmap(xyz.subspan(b * per, per), norms[b], out.subspan(b * per, per));
}

void confidence_feedback(std::span<const float> conf, std::span<float> out) {
  if (out.size() != conf.size()) throw Error("confidence_feedback: output size mismatch");
  for (size_t i = 0; i < conf.size(); ++i) out[i] = conf[i] / (1.0f + conf[i]);
}

std::vector<float> confidence_feedback(std::span<const float> conf) {
  std::vector<float> out(conf.size());
  confidence_feedback(conf, out);
  return out;
}

}  // namespace r3
