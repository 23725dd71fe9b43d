#include "runtime/ops/pixel_shuffle.h"

#include "runtime/ops/batch_split.h"
#include "runtime/ops/op_util.h"
#include "runtime/ops/pixel_shuffle_shader.h"

namespace r3::ops {

void record_pixel_shuffle(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& y, int r) {
  Context& ctx = cs.context();
  const std::string op = "pixel_shuffle";
  require(r >= 1 && r <= 64, op, "factor " + std::to_string(r) + " out of range 1..64");
  require(x.shape.size() == 3, op, "input must be [B, N, C*r*r], got " + x.shape_str());
  require(y.shape.size() == 4, op, "output must be [B, C, h*r, w*r], got " + y.shape_str());
  const int64_t B = y.shape[0], C = y.shape[1], Ho = y.shape[2], Wo = y.shape[3];
  require(B >= 1 && C >= 1 && Ho >= r && Wo >= r && Ho % r == 0 && Wo % r == 0, op,
          "output " + y.shape_str() + " must have H and W multiples of " + std::to_string(r));
  const int64_t h = Ho / r, w = Wo / r;
  require(x.shape == std::vector<int64_t>{B, h * w, C * r * r}, op,
          "input " + x.shape_str() + " is not [" + std::to_string(B) + ", " + std::to_string(h * w) + ", " +
              std::to_string(C * r * r) + "] for output " + y.shape_str());
  require_float32(op, {&x, &y});
  if (needs_batch_split(ctx, B, {&x, &y})) {
    for (int64_t b = 0; b < B; ++b) record_pixel_shuffle(cs, batch_item(x, b), batch_item(y, b), r);
    return;
  }
  require_int32_indexing(op, {x.numel()});

  SpecConstants sc;
  sc.set(PixelShuffleSpec::LocalSize, 64);
  const Kernel& k = ctx.kernels().get("pixel_shuffle", sc);
  const PixelShufflePush push{int32_t(B), int32_t(C), int32_t(h), int32_t(w), r};

  cs.dispatch(k, {bind(x, VK_FORMAT_R32_SFLOAT), bind(y)}, push, linear_groups(ctx, y.numel(), 64),
              "pixel_shuffle " + y.shape_str());
}

}  // namespace r3::ops
