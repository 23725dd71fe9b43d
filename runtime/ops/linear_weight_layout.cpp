#include "runtime/ops/linear_weight_layout.h"

#include <algorithm>
#include <string>

#include "core/dtype.h"
#include "core/error.h"

namespace r3::ops {

int64_t linear_packed_columns(int64_t N) { return (N + kLinearPackAlign - 1) / kLinearPackAlign * kLinearPackAlign; }
int64_t linear_packed_size(int64_t N, int64_t K) { return (K + 3) / 4 * linear_packed_columns(N) * 4; }

template <class T>
void pack_linear_weight_into(const T* w, int64_t N, int64_t K, T* out) {
  const int64_t NP = linear_packed_columns(N), K4 = (K + 3) / 4;
  // Blocks of 16 rows: reads stay sequential per row and each k4 writes one
  // contiguous run of 16 texels (a full model packs in ~1 s instead of ~10).
  // Every value is written once (the padding as zeros): no second pass over
  // freshly mapped memory.
  constexpr int64_t kRows = 16;
  for (int64_t n0 = 0; n0 < N; n0 += kRows) {
    const int64_t n1 = std::min(N, n0 + kRows);
    for (int64_t k4 = 0; k4 < K4; ++k4) {
      const int64_t k0 = 4 * k4, kc = std::min<int64_t>(4, K - k0);
      T* dst = out + (k4 * NP + n0) * 4;
      for (int64_t n = n0; n < n1; ++n, dst += 4) {
        const T* src = w + n * K + k0;
        for (int64_t c = 0; c < kc; ++c) dst[c] = src[c];
        for (int64_t c = kc; c < 4; ++c) dst[c] = T(0);
      }
    }
  }
  if (NP > N)
    for (int64_t k4 = 0; k4 < K4; ++k4) std::fill(out + (k4 * NP + N) * 4, out + (k4 + 1) * NP * 4, T(0));
}
template void pack_linear_weight_into<float>(const float*, int64_t, int64_t, float*);
template void pack_linear_weight_into<uint16_t>(const uint16_t*, int64_t, int64_t, uint16_t*);

void pack_linear_weight_to_f16(const float* w, int64_t N, int64_t K, uint16_t* out) {
  const int64_t NP = linear_packed_columns(N), K4 = (K + 3) / 4;
  // As pack_linear_weight_into, converting each run of 16 texels on the way
  // (no float32 copy of the whole weight).
  constexpr int64_t kRows = 16;
  float run[kRows * 4];
  for (int64_t n0 = 0; n0 < N; n0 += kRows) {
    const int64_t n1 = std::min(N, n0 + kRows);
    for (int64_t k4 = 0; k4 < K4; ++k4) {
      const int64_t k0 = 4 * k4, kc = std::min<int64_t>(4, K - k0);
      float* t = run;
      for (int64_t n = n0; n < n1; ++n, t += 4) {
        const float* src = w + n * K + k0;
        for (int64_t c = 0; c < kc; ++c) t[c] = src[c];
        for (int64_t c = kc; c < 4; ++c) t[c] = 0.f;
      }
      floats_to_halves(run, out + (k4 * NP + n0) * 4, size_t((n1 - n0) * 4));
    }
  }
  if (NP > N)
    for (int64_t k4 = 0; k4 < K4; ++k4) std::fill(out + (k4 * NP + N) * 4, out + (k4 + 1) * NP * 4, uint16_t(0));
}

std::vector<float> pack_linear_weight(std::span<const float> w, int64_t N, int64_t K) {
  if (N < 1 || K < 1 || int64_t(w.size()) != N * K)
    throw Error("linear weight pack: weight has " + std::to_string(w.size()) + " values, not N*K = " +
                std::to_string(N) + "*" + std::to_string(K));
  std::vector<float> packed(size_t(linear_packed_size(N, K)));
  pack_linear_weight_into(w.data(), N, K, packed.data());
  return packed;
}

std::vector<float> unpack_linear_weight(std::span<const float> packed, int64_t N, int64_t K) {
  if (N < 1 || K < 1 || int64_t(packed.size()) != linear_packed_size(N, K))
    throw Error("linear weight unpack: packed weight has " + std::to_string(packed.size()) + " values, not " +
                std::to_string(linear_packed_size(N, K)) + " for N=" + std::to_string(N) + ", K=" + std::to_string(K));
  const int64_t NP = linear_packed_columns(N);
  std::vector<float> w(size_t(N * K));
  for (int64_t n = 0; n < N; ++n)
    for (int64_t k = 0; k < K; ++k) w[size_t(n * K + k)] = packed[size_t(((k / 4) * NP + n) * 4 + k % 4)];
  return w;
}

}  // namespace r3::ops
