#include "pipeline/geometry/affinity.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"

namespace r3 {

Eigen::VectorXd normdist_descriptor(const float* tokens, int h, int w, int channels) {
  if (h <= 0 || w <= 0 || channels <= 0)
    throw Error("normdist_descriptor: invalid token grid " + std::to_string(h) + "x" + std::to_string(w) + "x" +
                std::to_string(channels));
  const int h_top = h / 2, w_left = w / 2;
  Eigen::VectorXd desc = Eigen::VectorXd::Zero(4 * static_cast<Eigen::Index>(channels));
  for (int q = 0; q < 4; ++q) {
    const int y0 = q < 2 ? 0 : h_top, y1 = q < 2 ? h_top : h;
    const int x0 = q % 2 == 0 ? 0 : w_left, x1 = q % 2 == 0 ? w_left : w;
    const int count = (y1 - y0) * (x1 - x0);
    if (count == 0) continue;
    auto seg = desc.segment(static_cast<Eigen::Index>(q) * channels, channels);
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) {
        const float* t = tokens + (static_cast<size_t>(y) * w + x) * channels;
        for (int c = 0; c < channels; ++c) seg[c] += t[c];
      }
    seg /= count;
  }
  return desc / std::max(desc.norm(), 1e-12);
}

Eigen::VectorXd normdist_descriptor_checked(std::span<const float> tokens, int h, int w, int channels, size_t image) {
  const size_t expected = static_cast<size_t>(h) * w * channels;
  if (tokens.size() != expected)
    throw Error("normdist_affinity: image " + std::to_string(image) + " has " + std::to_string(tokens.size()) +
                " feature values, expected " + std::to_string(h) + "*" + std::to_string(w) + "*" +
                std::to_string(channels));
  return normdist_descriptor(tokens.data(), h, w, channels);
}

Eigen::MatrixXd normdist_affinity(size_t images, const std::function<Eigen::VectorXd(size_t)>& descriptor_of) {
  if (images == 0) throw Error("normdist_affinity: no images");
  Eigen::MatrixXd desc;
  for (size_t i = 0; i < images; ++i) {
    Eigen::VectorXd d = descriptor_of(i);
    if (i == 0) desc.resize(d.size(), static_cast<Eigen::Index>(images));
    desc.col(static_cast<Eigen::Index>(i)) = d;
  }
  return desc.transpose() * desc;
}

Eigen::MatrixXd normdist_affinity(const std::vector<std::vector<float>>& features, int h, int w, int channels) {
  return normdist_affinity(features.size(),
                           [&](size_t i) { return normdist_descriptor_checked(features[i], h, w, channels, i); });
}

}  // namespace r3
