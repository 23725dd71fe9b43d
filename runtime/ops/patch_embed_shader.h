#pragma once
// Host side of shaders/patch_embed.comp: its push-constant block and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

struct PatchEmbedPush {
  int32_t B, Cin, H, W;
  int32_t C, h, w;
  int32_t m_tiles, tiles;
};
static_assert(PushConstantBlock<PatchEmbedPush> && sizeof(PatchEmbedPush) == 9 * 4);

enum class PatchEmbedSpec : uint32_t {
  LocalSize = 0,
  TileM = 1,  // tokens per invocation
  TileN = 2,  // channels per invocation
  Patch = 3,
  Vec4 = 4,
};

}  // namespace r3::ops
