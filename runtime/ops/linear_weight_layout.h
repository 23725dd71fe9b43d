#pragma once
// The packed Linear weight layout the tiled and shared-memory GEMMs read, and
// the host code that packs PyTorch [N, K] weights into it (at model load,
// straight into mapped device memory). Host only: no Vulkan here.
#include <cstdint>
#include <span>
#include <vector>

namespace r3::ops {

// Packed Linear weight layout, [K4][NP][4] with K4 = ceil(K/4) and NP = N
// rounded up to kLinearPackAlign, zero padded: float index (k4*NP + n)*4 + c
// holds W[n, 4*k4 + c], i.e. RGBA texel k4*NP + n holds W[n, 4k4 .. 4k4+3], so
// invocations computing adjacent columns read adjacent texels.
constexpr int64_t kLinearPackAlign = 16;
int64_t linear_packed_columns(int64_t N);                  // NP
int64_t linear_packed_size(int64_t N, int64_t K);          // K4 * NP * 4 floats

// Host-side packing of w [N, K] (row-major, PyTorch layout) into the layout above.
std::vector<float> pack_linear_weight(std::span<const float> w, int64_t N, int64_t K);
// The same into `out` (linear_packed_size(N, K) elements, padding zeroed), for
// float32 or raw float16 bits (uint16_t): packing moves values, never converts.
template <class T>
void pack_linear_weight_into(const T* w, int64_t N, int64_t K, T* out);
// Packs float32 w [N, K] into the layout above as float16 (round to nearest even).
void pack_linear_weight_to_f16(const float* w, int64_t N, int64_t K, uint16_t* out);
// Its inverse (drops the padding): for tests and debugging.
std::vector<float> unpack_linear_weight(std::span<const float> packed, int64_t N, int64_t K);

}  // namespace r3::ops
