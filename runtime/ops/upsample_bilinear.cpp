#include "runtime/ops/upsample_bilinear.h"

#include <array>

#include "runtime/ops/batch_split.h"
#include "runtime/ops/op_util.h"
#include "runtime/ops/upsample_bilinear_shader.h"

namespace r3::ops {

namespace {
// PyTorch's area_pixel_compute_scale for align_corners=True, in float.
float align_corners_scale(int64_t in, int64_t out) { return out > 1 ? float(in - 1) / float(out - 1) : 0.0f; }
}  // namespace

void record_upsample_bilinear2x(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& y) {
  Context& ctx = cs.context();
  const std::string op = "upsample_bilinear2x";
  require(x.shape.size() == 4, op, "input must be [B, C, H, W], got " + x.shape_str());
  const int64_t B = x.shape[0], C = x.shape[1], H = x.shape[2], W = x.shape[3];
  require(B >= 1 && C >= 1 && H >= 1 && W >= 1, op, "empty input " + x.shape_str());
  require(y.shape == std::vector<int64_t>{B, C, 2 * H, 2 * W}, op,
          "output " + y.shape_str() + " is not twice the size of input " + x.shape_str());
  require_float32(op, {&x, &y});
  if (needs_batch_split(ctx, B, {&x, &y})) {
    for (int64_t b = 0; b < B; ++b) record_upsample_bilinear2x(cs, batch_item(x, b), batch_item(y, b));
    return;
  }
  require_int32_indexing(op, {y.numel()});

  const int tx = 8;  // outputs per invocation along a row; workgroups of 8 x 8 invocations
  const std::array<uint32_t, 3> groups{ceil_div(ceil_div(2 * W, tx), 8), ceil_div(2 * H, 8), uint32_t(B * C)};
  require(groups[1] <= ctx.info().max_workgroup_count[1] && groups[2] <= ctx.info().max_workgroup_count[2], op,
          "input " + x.shape_str() + " exceeds the device's workgroup counts");
  const bool vec_y = W % 2 == 0 && y.offset % 16 == 0;
  SpecConstants sc;
  sc.set(UpsampleBilinearSpec::OutputsPerInvocation, tx).set(UpsampleBilinearSpec::Vec4Output, vec_y ? 1 : 0);
  const Kernel& k = ctx.kernels().get("upsample_bilinear", sc);
  const UpsampleBilinearPush push{int32_t(B * C),    int32_t(H), int32_t(W), int32_t(2 * H), int32_t(2 * W),
                                  align_corners_scale(H, 2 * H), align_corners_scale(W, 2 * W)};

  cs.dispatch(k, {bind(x, VK_FORMAT_R32_SFLOAT), bind(y)}, push, groups,
              "upsample_bilinear2x " + std::to_string(C) + "x" + std::to_string(H) + "x" + std::to_string(W));
}

}  // namespace r3::ops
