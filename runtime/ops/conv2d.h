#pragma once
// 2D convolution over NCHW tensors (PyTorch Conv2d semantics, zero padding),
// with the fusions the DPT head needs: ReLU applied to the input on load (the
// pre-activation ResidualConvUnit) and a residual added to the output, so
// RCU(x) = x + conv2(relu(conv1(relu(x)))) is two dispatches.
#include "runtime/command_stream.h"

namespace r3::ops {

struct Conv2dParams {
  int stride = 1;                          // both axes
  int pad = 0;                             // zero padding, both axes
  bool relu_input = false;                 // y = conv(relu(x))
  const DeviceTensor* residual = nullptr;  // [B, Cout, Ho, Wo], added last
};

// Output size of one axis: floor((n + 2*pad - k) / stride) + 1.
int64_t conv2d_output_size(int64_t n, int64_t k, int stride, int pad);

// x: [B, Cin, H, W], w: [Cout, Cin, kh, kw], bias: [Cout] or null,
// y: [B, Cout, Ho, Wo]. y must not overlap x, w, bias or residual.
// FLOPs: 2 * B * Cout * Ho * Wo * Cin * kh * kw.
void record_conv2d(CommandStream& cs, Context& ctx, const DeviceTensor& x, const DeviceTensor& w,
                   const DeviceTensor* bias, const DeviceTensor& y, const Conv2dParams& params = {});

}  // namespace r3::ops
