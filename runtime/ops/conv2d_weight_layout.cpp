#include "runtime/ops/conv2d_weight_layout.h"

#include <algorithm>

#include "core/dtype.h"

namespace r3::ops {

int64_t conv2d_packed_cout(int64_t cout) { return (cout + 15) / 16 * 16; }

std::vector<int64_t> conv2d_packed_shape(int64_t cout, int64_t cin, int64_t kh, int64_t kw) {
  return {(cin + 3) / 4 * kh * kw, conv2d_packed_cout(cout), 4};
}

int64_t conv2d_packed_size(int64_t cout, int64_t cin, int64_t kh, int64_t kw) {
  return (cin + 3) / 4 * kh * kw * conv2d_packed_cout(cout) * 4;
}

namespace {

// Writes one packed row of texels (channel block c4, tap) through `put(dst
// index, source index or -1 for zero)`: every destination value once, in order.
template <class Put>
void pack_rows(int64_t cout, int64_t cin, int64_t taps, Put put) {
  const int64_t coutp = conv2d_packed_cout(cout), cin4 = (cin + 3) / 4;
  int64_t i = 0;
  for (int64_t c4 = 0; c4 < cin4; ++c4)
    for (int64_t tap = 0; tap < taps; ++tap)
      for (int64_t o = 0; o < coutp; ++o)
        for (int64_t e = 0; e < 4; ++e, ++i) {
          const int64_t c = 4 * c4 + e;
          put(i, o < cout && c < cin ? (o * cin + c) * taps + tap : -1);
        }
}

}  // namespace

template <class T>
void pack_conv2d_weight_into(const T* w, int64_t cout, int64_t cin, int64_t kh, int64_t kw, T* out) {
  pack_rows(cout, cin, kh * kw, [&](int64_t i, int64_t src) { out[i] = src < 0 ? T(0) : w[src]; });
}

template void pack_conv2d_weight_into<float>(const float*, int64_t, int64_t, int64_t, int64_t, float*);
template void pack_conv2d_weight_into<uint16_t>(const uint16_t*, int64_t, int64_t, int64_t, int64_t, uint16_t*);

void pack_conv2d_weight_to_f16(const float* w, int64_t cout, int64_t cin, int64_t kh, int64_t kw, uint16_t* out) {
  // The DPT filters are a few MiB at most: convert after packing in float32.
  std::vector<float> packed(size_t(conv2d_packed_size(cout, cin, kh, kw)));
  pack_conv2d_weight_into(w, cout, cin, kh, kw, packed.data());
  floats_to_halves(packed.data(), out, packed.size());
}

}  // namespace r3::ops
