#include "runtime/ops/tokens_to_nchw.h"

#include "runtime/ops/batch_split.h"
#include "runtime/ops/op_util.h"
#include "runtime/ops/tokens_to_nchw_shader.h"

namespace r3::ops {

void record_tokens_to_nchw(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& y) {
  Context& ctx = cs.context();
  const std::string op = "tokens_to_nchw";
  require(x.shape.size() == 3, op, "input must be [B, N, C], got " + x.shape_str());
  require(y.shape.size() == 4, op, "output must be [B, C, h, w], got " + y.shape_str());
  const int64_t B = x.shape[0], N = x.shape[1], C = x.shape[2];
  require(B >= 1 && N >= 1 && C >= 1, op, "empty input " + x.shape_str());
  require(y.shape[0] == B && y.shape[1] == C && y.shape[2] * y.shape[3] == N, op,
          "output " + y.shape_str() + " does not hold the tokens " + x.shape_str());
  require_float32(op, {&x, &y});
  if (needs_batch_split(ctx, B, {&x, &y})) {
    for (int64_t b = 0; b < B; ++b) record_tokens_to_nchw(cs, batch_item(x, b), batch_item(y, b));
    return;
  }
  require_int32_indexing(op, {x.numel()});

  const int tn = 4;
  SpecConstants sc;
  sc.set(TokensToNchwSpec::LocalSize, 64).set(TokensToNchwSpec::TilePixels, tn);
  const Kernel& k = ctx.kernels().get("tokens_to_nchw", sc);
  const TokensToNchwPush push{int32_t(B), int32_t(N), int32_t(C), int32_t(ceil_div(N, tn))};

  cs.dispatch(k, {bind(x, VK_FORMAT_R32_SFLOAT), bind(y)}, push, linear_groups(ctx, B * C * int64_t(push.ntiles), 64),
              "tokens_to_nchw " + x.shape_str());
}

}  // namespace r3::ops
