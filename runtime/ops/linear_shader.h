#pragma once
// Host side of the GEMM shaders (shaders/gemm.comp, gemm_tiled.comp,
// gemm_smem.comp) and shaders/linear_weight_pack.comp: their push-constant
// blocks and specialization ids.
#include <cstdint>

#include "runtime/kernel.h"

namespace r3::ops {

// gemm.comp: the small-tile fallback for the PyTorch layout.
struct GemmPush {
  int32_t M, N, K;
  int32_t tiles_n;  // ceil(N / TileN)
};
static_assert(PushConstantBlock<GemmPush> && sizeof(GemmPush) == 4 * 4);

enum class GemmSpec : uint32_t {
  LocalSize = 0,
  TileM = 1,
  TileN = 2,
  Vec4 = 3,
  HasBias = 4,
  Activation = 5,  // 0 none, 1 exact GELU
  HasResidual = 6,
};

// gemm_tiled.comp: large register tiles (CPU devices).
struct GemmTiledPush {
  int32_t M, N, K;
  int32_t tiles_n;  // column tiles
  int32_t tiles;    // all tiles
  int32_t wn;       // W texel columns: NP (packed) or N (PyTorch layout)
  int32_t has_bias, has_residual;
};
static_assert(PushConstantBlock<GemmTiledPush> && sizeof(GemmTiledPush) == 8 * 4);

enum class GemmTiledSpec : uint32_t {
  LocalSize = 0,
  TileM = 1,
  TileN = 2,
  Vec4Input = 3,   // VEC_X
  PackedWeight = 4,
  Interleave = 5,    // column order: 0 adjacent, 1 lane-interleaved, 2 lane-interleaved groups of 4
  Activation = 6,    // 0 none, 1 exact GELU
  Vec4Output = 7,    // VEC_Y: RGBA epilogue
  UnrollActivation = 8,  // UNROLL_ACT: the GELU epilogue unrolled too
};

// gemm_smem.comp: shared-memory blocks (GPUs).
struct GemmSmemPush {
  int32_t M, N, K;
  int32_t wn;  // W texel columns: NP (packed) or N (PyTorch layout)
  int32_t has_bias, has_residual;
};
static_assert(PushConstantBlock<GemmSmemPush> && sizeof(GemmSmemPush) == 6 * 4);

enum class GemmSmemSpec : uint32_t {
  LocalSize = 0,  // (BM / TM) * (BN / TN)
  BlockM = 1,
  BlockN = 2,
  BlockK = 3,
  TileM = 4,
  TileN = 5,
  Vec4Input = 6,  // VEC_X
  PackedWeight = 7,
  Activation = 8,
};

struct LinearWeightPackPush {
  int32_t N, K, NP, total;  // total = K4 * NP * 4
};
static_assert(PushConstantBlock<LinearWeightPackPush> && sizeof(LinearWeightPackPush) == 4 * 4);

enum class LinearWeightPackSpec : uint32_t { LocalSize = 0 };

}  // namespace r3::ops
