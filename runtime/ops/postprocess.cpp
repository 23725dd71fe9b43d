#include "runtime/ops/postprocess.h"

#include "runtime/ops/batch_split.h"
#include "runtime/ops/op_util.h"
#include "runtime/ops/postprocess_shader.h"

namespace r3::ops {

void record_postprocess(CommandStream& cs, const DeviceTensor& head_out, const DeviceTensor& pts3d,
                        const DeviceTensor& conf) {
  Context& ctx = cs.context();
  const std::string op = "postprocess";
  require(head_out.shape.size() == 4 && head_out.shape[1] == 4, op, "head output must be [B, 4, H, W], got " + head_out.shape_str());
  const int64_t B = head_out.shape[0], H = head_out.shape[2], W = head_out.shape[3];
  require(B >= 1 && H >= 1 && W >= 1, op, "empty head output " + head_out.shape_str());
  require(pts3d.shape == std::vector<int64_t>{B, H, W, 3}, op, "pts3d " + pts3d.shape_str() + " is not [B, H, W, 3]");
  require(conf.shape == std::vector<int64_t>{B, H, W}, op, "conf " + conf.shape_str() + " is not [B, H, W]");
  require_float32(op, {&head_out, &pts3d, &conf});
  if (needs_batch_split(ctx, B, {&head_out, &pts3d, &conf})) {
    for (int64_t b = 0; b < B; ++b)
      record_postprocess(cs, batch_item(head_out, b), batch_item(pts3d, b), batch_item(conf, b));
    return;
  }
  require_int32_indexing(op, {head_out.numel()});

  SpecConstants sc;
  sc.set(PostprocessSpec::LocalSize, 64);
  const Kernel& k = ctx.kernels().get("postprocess", sc);
  const PostprocessPush push{int32_t(B), int32_t(H * W)};

  cs.dispatch(k, {bind(head_out, VK_FORMAT_R32_SFLOAT), bind(pts3d), bind(conf)}, push, linear_groups(ctx, B * H * W, 64),
              "postprocess " + std::to_string(H) + "x" + std::to_string(W));
}

}  // namespace r3::ops
