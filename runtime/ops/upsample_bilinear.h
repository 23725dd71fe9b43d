#pragma once
// Bilinear x2 upsampling with align_corners=True, matching PyTorch's
// F.interpolate(x, scale_factor=2, mode='bilinear', align_corners=True).
#include "runtime/command_stream.h"

namespace r3::ops {

// x: [B, C, H, W], y: [B, C, 2H, 2W]. Bytes moved: ~4 * (x.numel() + y.numel()).
void record_upsample_bilinear2x(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& y);

}  // namespace r3::ops
