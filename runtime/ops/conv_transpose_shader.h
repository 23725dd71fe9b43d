#pragma once
// Host side of shaders/conv_transpose.comp: its push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct ConvTransposePush {
  int32_t B, Cin, H, W;
  int32_t Cout, S;
  int32_t ptiles, co_blocks, tiles;
  int32_t has_bias;
};
static_assert(PushConstantBlock<ConvTransposePush> && sizeof(ConvTransposePush) == 10 * 4);

enum class ConvTransposeSpec : uint32_t {
  LocalSize = 0,
  TileCout = 1,    // TCO
  TilePixels = 2,  // TP
};

}  // namespace r3::ops
