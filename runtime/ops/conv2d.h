#pragma once
// 2D convolution over NCHW tensors (PyTorch Conv2d semantics, zero padding),
// with the fusions the DPT head needs: ReLU applied to the input on load (the
// pre-activation ResidualConvUnit) and up to two residuals added to the output,
// so RCU(x) = x + conv2(relu(conv1(relu(x)))) is two dispatches and the fusion
// block input a + RCU1(b) = (conv2(relu(conv1(relu(b)))) + b) + a as well
// (residual = b, residual2 = a, PyTorch's order of additions).
#include "runtime/command_stream.h"
#include "runtime/context.h"
#include "runtime/tuning.h"

namespace r3::ops {

struct Conv2dParams {
  int stride = 1;                          // both axes
  int pad = 0;                             // zero padding, both axes
  bool relu_input = false;                 // y = conv(relu(x))
  const DeviceTensor* residual = nullptr;   // [B, Cout, Ho, Wo], added after the bias
  const DeviceTensor* residual2 = nullptr;  // [B, Cout, Ho, Wo], added after `residual`
  int tile_co = 0, tile_px = 0;             // register tile override (multiples of 4; 0: by device)
};

// A Conv2d weight repacked for conv2d.comp: [ceil(Cin/4)*kh*kw, CoutP, 4], texel
// (c4*kh*kw + tap)*CoutP + o holding w[o, 4c4..4c4+3, tap]; CoutP = Cout rounded
// up to 16, channels past Cin or Cout zero filled. Float32, or float16 when
// packed on the host (runtime/ops/conv2d_weight_layout.h).
struct PackedConv2dWeight {
  DeviceTensor packed;
  int64_t cout = 0, cin = 0, kh = 0, kw = 0;
};

// Records the repacking of w [Cout, Cin, kh, kw] (PyTorch Conv2d layout, float32
// or float16) into a new float32 device tensor. Pack once at model load;
// dispatches later in the same stream may use the result (the stream orders them).
PackedConv2dWeight record_pack_conv2d_weight(CommandStream& cs, const DeviceTensor& w,
                                             const std::string& label = "conv2d weight (packed)");

// Kernel tuning (runtime/tuning.h): with no tile forced, record_conv2d takes
// its register tile from the tuning table (knobs tco: output channels, tpx:
// pixels per invocation), or its built-in default.
std::string conv2d_shape_class(const std::vector<int64_t>& xshape, const PackedConv2dWeight& w, bool bias,
                               const Conv2dParams& params);
// The tiles tried on `info`, the built-in default first.
std::vector<KernelConfig> conv2d_candidates(const DeviceInfo& info, int64_t cout, int64_t kh, int64_t kw, int stride,
                                            int64_t wo);
Conv2dParams with_conv2d_config(Conv2dParams params, const KernelConfig& config);

// Output size of one axis: floor((n + 2*pad - k) / stride) + 1.
int64_t conv2d_output_size(int64_t n, int64_t k, int stride, int pad);

// x: [B, Cin, H, W], w: packed weight of [Cout, Cin, kh, kw], bias: [Cout] or
// null (float32 or float16), y: [B, Cout, Ho, Wo]; activations float32.
// y must not overlap x, w, bias or the residuals.
// FLOPs: 2 * B * Cout * Ho * Wo * Cin * kh * kw.
void record_conv2d(CommandStream& cs, const DeviceTensor& x, const PackedConv2dWeight& w,
                   const DeviceTensor* bias, const DeviceTensor& y, const Conv2dParams& params = {});

// The same with w [Cout, Cin, kh, kw] in PyTorch layout, repacked into a
// temporary on every call (one extra small dispatch; prefer packing once).
void record_conv2d(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& w,
                   const DeviceTensor* bias, const DeviceTensor& y, const Conv2dParams& params = {});

}  // namespace r3::ops
