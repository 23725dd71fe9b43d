#pragma once
// Host side of shaders/add.comp: its push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct AddPush {
  int32_t texels;  // n / 4 (Vec4) or n
};
static_assert(PushConstantBlock<AddPush> && sizeof(AddPush) == 1 * 4);

enum class AddSpec : uint32_t {
  LocalSize = 0,
  Vec4 = 1,                 // RGBA32F texels (n % 4 == 0), else R32F
  TexelsPerInvocation = 2,  // PER
};

}  // namespace r3::ops
