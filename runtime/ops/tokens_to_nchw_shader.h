#pragma once
// Host side of shaders/tokens_to_nchw.comp: its push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct TokensToNchwPush {
  int32_t B, N, C;
  int32_t ntiles;  // ceil(N / TilePixels)
};
static_assert(PushConstantBlock<TokensToNchwPush> && sizeof(TokensToNchwPush) == 4 * 4);

enum class TokensToNchwSpec : uint32_t {
  LocalSize = 0,
  TilePixels = 1,  // TN: pixels of one channel per invocation
};

}  // namespace r3::ops
