#include "runtime/ops/crop.h"

#include "runtime/ops/batch_split.h"
#include "runtime/ops/crop_shader.h"
#include "runtime/ops/op_util.h"

namespace r3::ops {

void record_crop(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& y) {
  Context& ctx = cs.context();
  const std::string op = "crop";
  require(x.shape.size() == 4 && y.shape.size() == 4, op, "input and output must be [B, C, H, W], got " + x.shape_str() +
                                                              " and " + y.shape_str());
  require(y.shape[0] == x.shape[0] && y.shape[1] == x.shape[1] && y.shape[2] >= 1 && y.shape[3] >= 1 &&
              y.shape[2] <= x.shape[2] && y.shape[3] <= x.shape[3],
          op, "output " + y.shape_str() + " is not a crop of input " + x.shape_str());
  require_float32(op, {&x, &y});
  if (needs_batch_split(ctx, x.shape[0], {&x, &y})) {
    for (int64_t b = 0; b < x.shape[0]; ++b) record_crop(cs, batch_item(x, b), batch_item(y, b));
    return;
  }
  require_int32_indexing(op, {x.numel()});

  SpecConstants sc;
  sc.set(CropSpec::LocalSize, 64);
  const Kernel& k = ctx.kernels().get("crop", sc);
  const CropPush push{int32_t(x.shape[0] * x.shape[1]), int32_t(x.shape[2]), int32_t(x.shape[3]), int32_t(y.shape[2]),
                      int32_t(y.shape[3])};

  cs.dispatch(k, {bind(x, VK_FORMAT_R32_SFLOAT), bind(y)}, push, linear_groups(ctx, y.numel(), 64), "crop " + y.shape_str());
}

}  // namespace r3::ops
