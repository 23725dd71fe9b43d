#pragma once
// Host side of shaders/pixel_shuffle.comp: its push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct PixelShufflePush {
  int32_t B, C, h, w, r;
};
static_assert(PushConstantBlock<PixelShufflePush> && sizeof(PixelShufflePush) == 5 * 4);

enum class PixelShuffleSpec : uint32_t { LocalSize = 0 };

}  // namespace r3::ops
