#include "runtime/ops/conv_transpose.h"

#include "runtime/ops/batch_split.h"
#include "runtime/ops/conv_transpose_shader.h"
#include "runtime/ops/op_util.h"
#include "runtime/ops/param_format.h"

namespace r3::ops {

void record_conv_transpose(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& w,
                           const DeviceTensor* bias, const DeviceTensor& y, int stride) {
  Context& ctx = cs.context();
  const std::string op = "conv_transpose";
  require(x.shape.size() == 4, op, "input must be [B, Cin, H, W], got " + x.shape_str());
  require(stride >= 1 && stride <= 16, op, "stride " + std::to_string(stride) + " out of range 1..16");
  const int64_t B = x.shape[0], Cin = x.shape[1], H = x.shape[2], W = x.shape[3];
  require(B >= 1 && Cin >= 1 && H >= 1 && W >= 1, op, "empty input " + x.shape_str());
  require(w.shape.size() == 4 && w.shape[0] == Cin && w.shape[2] == stride && w.shape[3] == stride && w.shape[1] >= 1, op,
          "weight " + w.shape_str() + " is not [Cin=" + std::to_string(Cin) + ", Cout, " + std::to_string(stride) + ", " +
              std::to_string(stride) + "] (kernel must equal the stride)");
  const int64_t Cout = w.shape[1];
  const std::vector<int64_t> yshape{B, Cout, H * stride, W * stride};
  require(y.shape == yshape, op, "output " + y.shape_str() + " is not [" + std::to_string(B) + ", " + std::to_string(Cout) +
                                     ", " + std::to_string(H * stride) + ", " + std::to_string(W * stride) + "]");
  require(!bias || bias->numel() == Cout, op, "bias must have " + std::to_string(Cout) + " values");
  require_float32(op, {&x, &y}, "float32 activations");
  require(is_param_dtype(w) && is_param_dtype(bias), op, "weight and bias must be float32 or float16");
  if (needs_batch_split(ctx, B, {&x, &y})) {
    for (int64_t b = 0; b < B; ++b) record_conv_transpose(cs, batch_item(x, b), w, bias, batch_item(y, b), stride);
    return;
  }
  require_int32_indexing(op, {x.numel(), y.numel()});

  const int max_tile = ctx.info().is_cpu() ? 16 : 8;
  const int tco = std::min(Cout > 8 ? 16 : Cout > 4 ? 8 : 4, max_tile);
  const int tp = std::min(H * W > 8 ? 16 : H * W > 4 ? 8 : 4, max_tile);
  SpecConstants sc;
  sc.set(ConvTransposeSpec::LocalSize, 64).set(ConvTransposeSpec::TileCout, tco).set(ConvTransposeSpec::TilePixels, tp);
  const Kernel& k = ctx.kernels().get("conv_transpose", sc);
  ConvTransposePush push{};

  push.B = int32_t(B), push.Cin = int32_t(Cin), push.H = int32_t(H), push.W = int32_t(W);
  push.Cout = int32_t(Cout), push.S = stride;
  push.ptiles = int32_t(ceil_div(H * W, tp));
  push.co_blocks = int32_t(ceil_div(Cout, tco));
  const int64_t tiles = B * push.co_blocks * int64_t(stride) * stride * push.ptiles;
  require_int32_indexing(op, {tiles}, "tile count");

  push.tiles = int32_t(tiles);
  push.has_bias = bias ? 1 : 0;
  cs.dispatch(k, {bind(x, VK_FORMAT_R32_SFLOAT), bind(w, param_texel_format(w)),
                  bind_optional(ctx, bias, param_texel_format(bias)), bind(y)}, push,
              linear_groups(ctx, tiles, 64),
              "conv_transpose " + std::to_string(Cin) + "->" + std::to_string(Cout) + " s" + std::to_string(stride) + " " +
                  std::to_string(H) + "x" + std::to_string(W));
}

}  // namespace r3::ops
