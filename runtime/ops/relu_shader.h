#pragma once
// Host side of shaders/relu.comp: its push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct ReluPush {
  int32_t n;
};
static_assert(PushConstantBlock<ReluPush> && sizeof(ReluPush) == 1 * 4);

enum class ReluSpec : uint32_t {
  LocalSize = 0,
  Vec4 = 1,
};

}  // namespace r3::ops
