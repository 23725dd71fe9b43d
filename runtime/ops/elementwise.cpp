#include "runtime/ops/elementwise.h"

#include "runtime/ops/elementwise_shader.h"
#include "runtime/ops/op_util.h"

namespace r3::ops {

void record_add(CommandStream& cs, const DeviceTensor& a, const DeviceTensor& b,
                const DeviceTensor& y) {
  Context& ctx = cs.context();
  const std::string op = "add";
  const int64_t n = a.numel();
  require(n > 0, op, "input " + a.shape_str() + " is empty");
  require(b.numel() == n && y.numel() == n, op,
          "element counts differ: a " + a.shape_str() + ", b " + b.shape_str() + ", y " + y.shape_str());
  require_float32(op, {&a, &b, &y});
  require_int32_indexing(op, {n}, "input " + a.shape_str());
  require_no_partial_overlap(op, y, {&a, &b});

  const bool vec4 = n % 4 == 0 && a.offset % 16 == 0 && b.offset % 16 == 0 && y.offset % 16 == 0;
  const int per = 4;
  SpecConstants sc;
  sc.set(AddSpec::LocalSize, 64).set(AddSpec::Vec4, vec4 ? 1 : 0).set(AddSpec::TexelsPerInvocation, per);
  const Kernel& k = ctx.kernels().get("add", sc);
  const int64_t texels = vec4 ? n / 4 : n;
  const AddPush push{int32_t(texels)};

  const VkFormat fmt = vec4 ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT;
  cs.dispatch(k, {bind(a, fmt), bind(b, fmt), bind(y), bind(y)}, push, linear_groups(ctx, ceil_div(texels, per), 64),
              "add " + std::to_string(n));
}

}  // namespace r3::ops
