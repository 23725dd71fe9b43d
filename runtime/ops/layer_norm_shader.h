#pragma once
// Host side of shaders/layer_norm.comp and shaders/layer_norm_subgroup.comp
// (the same interface): push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct LayerNormPush {
  int32_t M, C;
  float eps;
};
static_assert(PushConstantBlock<LayerNormPush> && sizeof(LayerNormPush) == 3 * 4);

enum class LayerNormSpec : uint32_t {
  LocalSize = 0,
  Vec4 = 1,
};

}  // namespace r3::ops
