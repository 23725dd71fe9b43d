#pragma once
// Host side of shaders/attention.comp: its push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct AttentionPush {
  int32_t B, H, nq, nk;
  int32_t q_stride, q_offset;  // in RGBA texels
  int32_t k_stride, k_offset;
  int32_t v_stride, v_offset;
  int32_t groups;              // ceil(nq / QueriesPerInvocation)
  float scale_log2;            // scale * log2(e): the shader works in base 2
};
static_assert(PushConstantBlock<AttentionPush> && sizeof(AttentionPush) == 12 * 4);

enum class AttentionSpec : uint32_t {
  LocalSize = 0,
  QueriesPerInvocation = 1,  // TQ
  KeyBlock = 2,              // KB
  HeadDim = 3,               // D, a multiple of 4
};

}  // namespace r3::ops
