#pragma once
// The packed Linear weight layout the tiled and shared-memory GEMMs read, and
// the host code that packs PyTorch [N, K] weights into it (at model load,
// straight into mapped device memory). Host only: no Vulkan here.
#include <cstdint>
#include <span>
#include <vector>

namespace r3::ops {

// Packed Linear weight layout, [K4][NP][4] with K4 = ceil(K/4) and NP = N
// rounded up to kLinearPackAlign, zero padded: RGBA texel k4*NP + slot(n) holds
// W[n, 4k4 .. 4k4+3]. Within each block of 32 columns, column 4l + c sits in
// slot 8c + l: the 8 lanes of a subgroup that take column groups 4l..4l+3
// (gemm_tiled.comp's column order 2) then read 8 adjacent texels per fetch,
// and each lane still owns 4 adjacent output columns to store as one vec4.
constexpr int64_t kLinearPackAlign = 32;
constexpr int64_t linear_pack_slot(int64_t n) { return (n & ~int64_t(31)) | ((n & 3) << 3) | ((n >> 2) & 7); }
constexpr int64_t linear_pack_column(int64_t slot) {
  return (slot & ~int64_t(31)) | ((slot & 7) << 2) | ((slot >> 3) & 3);
}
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
