#include "runtime/ops/relu.h"

#include "runtime/ops/op_util.h"
#include "runtime/ops/relu_shader.h"

namespace r3::ops {

void record_relu(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& y) {
  Context& ctx = cs.context();
  const std::string op = "relu";
  require(x.numel() == y.numel() && x.numel() >= 1, op, "input " + x.shape_str() + " and output " + y.shape_str() +
                                                            " must have the same number of elements");
  require_float32(op, {&x, &y});
  require_int32_indexing(op, {x.numel()});

  const int64_t n = x.numel();
  const bool vec4 = n % 4 == 0 && x.offset % 16 == 0;
  SpecConstants sc;
  sc.set(ReluSpec::LocalSize, 64).set(ReluSpec::Vec4, vec4 ? 1 : 0);
  const Kernel& k = ctx.kernels().get("relu", sc);
  const ReluPush push{int32_t(n)};

  cs.dispatch(k, {bind(x, vec4 ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT), bind(y)}, push,
              linear_groups(ctx, vec4 ? n / 4 : n, 64), "relu " + x.shape_str());
}

}  // namespace r3::ops
