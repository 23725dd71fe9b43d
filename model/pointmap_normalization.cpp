#include "model/pointmap_normalization.h"

#include <cmath>
#include <string>

#include "runtime/error.h"

namespace r3 {

namespace {
void check_xyz(std::span<const float> xyz, const char* what) {
  if (xyz.empty() || xyz.size() % 3 != 0)
    throw Error(std::string(what) + ": " + std::to_string(xyz.size()) + " floats is not a non-empty xyz pointmap");
}
}  // namespace

PointmapNormalization compute_pointmap_normalization(std::span<const float> xyz) {
  check_xyz(xyz, "compute_pointmap_normalization");
  const size_t n = xyz.size() / 3;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    Eigen::Vector3d p(xyz[i * 3], xyz[i * 3 + 1], xyz[i * 3 + 2]);
    if (!p.allFinite())
      throw Error("compute_pointmap_normalization: non-finite point at pixel " + std::to_string(i));
    sum += p;
  }
  const Eigen::Vector3d mean = sum / double(n);
  // The reference subtracts the float32 mean; do the same so s matches it.
  const Eigen::Vector3f mean_f = mean.cast<float>();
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
