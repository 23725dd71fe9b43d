#pragma once
// Host side of shaders/upsample_bilinear.comp: its push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct UpsampleBilinearPush {
  int32_t planes, H, W, Ho, Wo;
  float scale_h, scale_w;  // align_corners scales, rounded to float on the host
};
static_assert(PushConstantBlock<UpsampleBilinearPush> && sizeof(UpsampleBilinearPush) == 7 * 4);

// The workgroup size is fixed (8 x 8) in the shader.
enum class UpsampleBilinearSpec : uint32_t {
  OutputsPerInvocation = 0,  // TX, a multiple of 4 when Vec4Output
  Vec4Output = 1,            // VEC_Y
};

}  // namespace r3::ops
