#pragma once
// Host side of shaders/crop.comp: its push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct CropPush {
  int32_t planes, H, W, h, w;
};
static_assert(PushConstantBlock<CropPush> && sizeof(CropPush) == 5 * 4);

enum class CropSpec : uint32_t { LocalSize = 0 };

}  // namespace r3::ops
