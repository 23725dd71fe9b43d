#pragma once
// Host side of shaders/postprocess.comp: its push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct PostprocessPush {
  int32_t B, HW;
};
static_assert(PushConstantBlock<PostprocessPush> && sizeof(PostprocessPush) == 2 * 4);

enum class PostprocessSpec : uint32_t { LocalSize = 0 };

}  // namespace r3::ops
