#include "runtime/ops/linear_weight_layout.h"

#include <algorithm>
#include <string>

#include "core/dtype.h"
#include "core/error.h"

namespace r3::ops {

int64_t linear_packed_columns(int64_t N) { return (N + kLinearPackAlign - 1) / kLinearPackAlign * kLinearPackAlign; }
int64_t linear_packed_size(int64_t N, int64_t K) { return (K + 3) / 4 * linear_packed_columns(N) * 4; }

namespace {

// Packs the rows of one block of 32 columns [n0, n0 + 32) for one k4 into
// `run` (32 texels in slot order; rows past N as zeros).
template <class T>
void pack_block_run(const T* w, int64_t N, int64_t K, int64_t n0, int64_t k4, T* run) {
  const int64_t k0 = 4 * k4, kc = std::min<int64_t>(4, K - k0);
  for (int64_t n = n0; n < n0 + kLinearPackAlign; ++n) {
    T* dst = run + (linear_pack_slot(n) - n0) * 4;
    if (n >= N) {
      std::fill(dst, dst + 4, T(0));
      continue;
    }
    const T* src = w + n * K + k0;
    for (int64_t c = 0; c < kc; ++c) dst[c] = src[c];
    for (int64_t c = kc; c < 4; ++c) dst[c] = T(0);
  }
}

}  // namespace

template <class T>
void pack_linear_weight_into(const T* w, int64_t N, int64_t K, T* out) {
  const int64_t NP = linear_packed_columns(N), K4 = (K + 3) / 4;
  // Blocks of 32 rows: reads stay sequential per row and each k4 writes one
  // contiguous run of 32 texels (a full model packs in ~1 s instead of ~10).
  // Every value, padding included, is written once: no second pass over
  // freshly mapped memory.
  for (int64_t n0 = 0; n0 < NP; n0 += kLinearPackAlign)
    for (int64_t k4 = 0; k4 < K4; ++k4) pack_block_run(w, N, K, n0, k4, out + (k4 * NP + n0) * 4);
}
template void pack_linear_weight_into<float>(const float*, int64_t, int64_t, float*);
template void pack_linear_weight_into<uint16_t>(const uint16_t*, int64_t, int64_t, uint16_t*);

void pack_linear_weight_to_f16(const float* w, int64_t N, int64_t K, uint16_t* out) {
  const int64_t NP = linear_packed_columns(N), K4 = (K + 3) / 4;
  // As pack_linear_weight_into, converting each run of 32 texels on the way
  // (no float32 copy of the whole weight).
  float run[kLinearPackAlign * 4];
  for (int64_t n0 = 0; n0 < NP; n0 += kLinearPackAlign)
    for (int64_t k4 = 0; k4 < K4; ++k4) {
      pack_block_run(w, N, K, n0, k4, run);
      floats_to_halves(run, out + (k4 * NP + n0) * 4, size_t(kLinearPackAlign * 4));
    }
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
    for (int64_t k = 0; k < K; ++k) w[size_t(n * K + k)] = packed[size_t(((k / 4) * NP + linear_pack_slot(n)) * 4 + k % 4)];
  return w;
}

}  // namespace r3::ops
