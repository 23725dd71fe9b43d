#pragma once
// Host side of shaders/conv2d.comp and shaders/conv_weight_pack.comp: their
// push-constant blocks and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct Conv2dPush {
  int32_t B, Cin, H, W;
  int32_t Cout, Ho, Wo, coutp;  // coutp: texels per tap row of the packed weight
  int32_t tiles_x, co_blocks, tiles;
  int32_t relu;                 // 1: ReLU on the input as it is loaded
  int32_t has_bias, has_residual, has_residual2;
};
static_assert(PushConstantBlock<Conv2dPush> && sizeof(Conv2dPush) == 15 * 4);

enum class Conv2dSpec : uint32_t {
  LocalSize = 0,
  TileCout = 1,     // TCO: output channels per invocation
  TilePixels = 2,   // TP: output pixels of a row per invocation
  KernelH = 3,
  KernelW = 4,
  Stride = 5,
  Pad = 6,
  Vec4Input = 7,    // VEC_X
  Interleave = 8,   // IL: pixels interleaved across a subgroup (1x1 only)
  Vec4Output = 9,   // VEC_Y
};

struct ConvWeightPackPush {
  int32_t Cout, Cin, T, CoutP, total;  // T = kh * kw taps
};
static_assert(PushConstantBlock<ConvWeightPackPush> && sizeof(ConvWeightPackPush) == 5 * 4);

enum class ConvWeightPackSpec : uint32_t { LocalSize = 0 };

}  // namespace r3::ops
