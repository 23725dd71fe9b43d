#include "pipeline/retrieval/asmk_kernel.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <numeric>

#include "core/error.h"

namespace r3 {

AggregatedImage aggregate_binary(const AsmkCodebook& cb, const float* x, int n, const std::vector<int32_t>& assignment,
                                 int m) {
  if (m <= 0 || assignment.size() != size_t(n) * size_t(m))
    throw Error("aggregate_binary: " + std::to_string(assignment.size()) + " assignments for " + std::to_string(n) +
                " descriptors x " + std::to_string(m));
  const int D = cb.dim;
  AggregatedImage out;
  out.words32 = (D + 31) / 32;
  // Rows of the (repeated) descriptor list in word order; stable, so each
  // word sums its descriptors in their original order, as numpy does.
  std::vector<int32_t> order(assignment.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int32_t a, int32_t b) { return assignment[size_t(a)] < assignment[size_t(b)]; });
  std::vector<float> residual(static_cast<size_t>(D));
  for (size_t s = 0; s < order.size();) {
    const int32_t w = assignment[size_t(order[s])];
    if (w < 0 || w >= cb.size) throw Error("aggregate_binary: visual word " + std::to_string(w) + " out of range");
    std::fill(residual.begin(), residual.end(), 0.f);
    const float* c = cb.centroid(w);
    for (; s < order.size() && assignment[size_t(order[s])] == w; ++s) {
      const float* row = x + size_t(order[s] / m) * size_t(D);
      for (int d = 0; d < D; ++d) residual[size_t(d)] += row[d] - c[d];
    }
    out.words.push_back(w);
    for (int j = 0; j < out.words32; ++j) {
      uint32_t packed = 0;
      const int d0 = 32 * j, d1 = std::min(D, d0 + 32);
      for (int d = d0; d < d1; ++d) packed = (packed << 1) | (residual[size_t(d)] > 0 ? 1u : 0u);
      packed <<= (d0 + 32 - d1);  // the last word's padding in the low bits
      out.bits.push_back(packed);
    }
  }
  return out;
}

bool asmk_match(const uint32_t* a, const uint32_t* b, int words32, float alpha, float threshold, float* out) {
  int h = 0;
  for (int j = 0; j < words32; ++j) h += std::popcount(a[j] ^ b[j]);
  const float s = -2.f * (float(h) / float(32 * words32)) + 1.f;
  if (!(s >= threshold)) return false;
  *out = std::pow(s, alpha);
  return true;
}

}  // namespace r3
