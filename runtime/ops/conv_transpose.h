#pragma once
// Transposed 2D convolution with kernel size = stride and no padding, the DPT
// head's upsampling (PyTorch ConvTranspose2d(k=s, stride=s, padding=0)).
#include "runtime/command_stream.h"

namespace r3::ops {

// x: [B, Cin, H, W], w: [Cin, Cout, s, s] (PyTorch ConvTranspose2d layout: in
// channels first), bias: [Cout] or null (weight and bias float32 or float16),
// y: [B, Cout, s*H, s*W].
// out[b,o,s*y+i,s*x+j] = bias[o] + sum_c x[b,c,y,x] * w[c,o,i,j].
// FLOPs: 2 * B * Cin * Cout * s*s * H * W.
void record_conv_transpose(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& w,
                           const DeviceTensor* bias, const DeviceTensor& y, int stride);

}  // namespace r3::ops
