#pragma once
// Host side of shaders/rope2d.comp: its push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct Rope2dPush {
  int32_t rows;  // batch * tokens_per_image
  int32_t tokens_per_image;
  int32_t grid_w;
  int32_t row_stride;  // floats per row
  int32_t col_offset;  // first rotated column
  int32_t num_heads;
  int32_t quarter;     // head_dim / 4
};
static_assert(PushConstantBlock<Rope2dPush> && sizeof(Rope2dPush) == 7 * 4);

enum class Rope2dSpec : uint32_t {
  LocalSize = 0,
  Vec4 = 1,
};

}  // namespace r3::ops
