#pragma once
// Top-left crop of an NCHW tensor, x[:, :, :h, :w] (the DPT head drops
// RefineNet4's extra row or column on odd token grids).
#include "runtime/command_stream.h"

namespace r3::ops {

// x: [B, C, H, W], y: [B, C, h, w] with h <= H, w <= W.
void record_crop(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& y);

}  // namespace r3::ops
