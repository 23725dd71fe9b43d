#pragma once
// Patch embedding: Conv2d(Cin, C, kernel=patch, stride=patch) with bias, its
// output written directly as tokens [B, N, C] (token n = y*w + x), as
// proj(x).flatten(2).transpose(1, 2) in CroCo's PatchEmbed.
#include "runtime/command_stream.h"

namespace r3::ops {

// img: [B, Cin, H, W] with H, W multiples of `patch`; w: [C, Cin, patch, patch];
// bias: [C] (weight and bias float32 or float16); tokens: [B, (H/patch)*(W/patch), C].
// FLOPs: 2 * B * N * C * Cin * patch^2.
void record_patch_embed(CommandStream& cs, const DeviceTensor& img, const DeviceTensor& w,
                        const DeviceTensor& bias, const DeviceTensor& tokens, int patch = 16);

}  // namespace r3::ops
