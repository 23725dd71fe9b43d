#pragma once
// Host-side packing of Conv2d weights into the layout conv2d.comp reads (the
// layout of ops::PackedConv2dWeight, also produced on the device by
// record_pack_conv2d_weight): [ceil(Cin/4)*kh*kw, CoutP, 4], texel
// (c4*kh*kw + tap)*CoutP + o holding w[o, 4c4..4c4+3, tap], CoutP = Cout
// rounded up to 16, zero past Cin and Cout. Weights that stay on the device
// (model/device_weights.h) are packed here while they are uploaded, so the
// device holds one copy, in the storage precision.
#include <cstdint>
#include <vector>

namespace r3::ops {

// Packed output channels: Cout rounded up to the 16 that conv2d.comp's tiles assume.
int64_t conv2d_packed_cout(int64_t cout);
// Shape of the packed tensor: {ceil(Cin/4)*kh*kw, CoutP, 4}.
std::vector<int64_t> conv2d_packed_shape(int64_t cout, int64_t cin, int64_t kh, int64_t kw);
// Values in the packed tensor (the product of its shape).
int64_t conv2d_packed_size(int64_t cout, int64_t cin, int64_t kh, int64_t kw);

// Packs w [Cout, Cin, kh, kw] (PyTorch layout) into `out` (conv2d_packed_size
// values, padding zeroed), for float32 or raw float16 bits (uint16_t): moves
// values, never converts.
template <class T>
void pack_conv2d_weight_into(const T* w, int64_t cout, int64_t cin, int64_t kh, int64_t kw, T* out);
// Packs float32 w into the layout above as float16 (round to nearest even).
void pack_conv2d_weight_to_f16(const float* w, int64_t cout, int64_t cin, int64_t kh, int64_t kw, uint16_t* out);

}  // namespace r3::ops
