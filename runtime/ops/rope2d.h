#pragma once
// 2D rotary position embedding (croco RoPE2D, 'RoPE100'), applied in place to
// the q or k columns of token rows, e.g. the fused qkv GEMM output [B*N, 3C]
// (q at column 0, k at column C) or a projq/projk output [B*N, C].
#include "runtime/command_stream.h"

namespace r3::ops {

struct RopeParams {
  int64_t batch = 1;             // images
  int64_t tokens_per_image = 0;  // N = grid_h * grid_w; token n sits at (y, x) = (n / grid_w, n % grid_w)
  int64_t grid_w = 0;
  int64_t row_stride = 0;        // floats from one token row to the next
  int64_t col_offset = 0;        // first rotated column of a row
  int64_t num_heads = 0;
  int64_t head_dim = 0;          // D, divisible by 4: dims [0,D/2) rotate with y, [D/2,D) with x
  float base = 100.f;
  // Optional cos/sin table from make_rope2d_table covering max(grid_h, grid_w)
  // positions for this head_dim and base; null: one is built for this call.
  const DeviceTensor* table = nullptr;
};

// cos/sin table [positions, 2, head_dim/4]: for position p and i in [0, D/4),
// angle = float(p) * (1.f / powf(base, i / float(D/4))) in fp32 as cuRoPE does,
// then cos and sin of that fp32 angle rounded from double.
DeviceTensor make_rope2d_table(Context& ctx, int64_t positions, int64_t head_dim, float base);

// Rotates columns [col_offset, col_offset + num_heads*head_dim) of each of the
// batch*tokens_per_image rows of `t` in place; all other values stay untouched.
// On a fused qkv [B*N, 3C] the q and k heads are adjacent, so one call with
// col_offset = 0 and num_heads = 2 * heads rotates both q and k.
void record_rope2d(CommandStream& cs, const DeviceTensor& t, const RopeParams& params);

}  // namespace r3::ops
