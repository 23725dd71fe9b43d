#pragma once
// Token rows to an NCHW feature map: rearrange 'b (h w) c -> b c h w'.
#include "runtime/command_stream.h"

namespace r3::ops {

// x: [B, N=h*w, C] (rows of C values), y: [B, C, h, w].
void record_tokens_to_nchw(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& y);

}  // namespace r3::ops
