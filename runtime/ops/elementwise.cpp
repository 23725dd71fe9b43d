#include "runtime/ops/elementwise.h"

#include "runtime/ops/op_util.h"

namespace r3::ops {

void record_add(CommandStream& cs, Context& ctx, const DeviceTensor& a, const DeviceTensor& b,
                const DeviceTensor& y) {
  const std::string op = "add";
  const int64_t n = a.numel();
  require(n > 0, op, "input " + a.shape_str() + " is empty");
  require(b.numel() == n && y.numel() == n, op,
          "element counts differ: a " + a.shape_str() + ", b " + b.shape_str() + ", y " + y.shape_str());
  require(a.dtype == DType::F32 && b.dtype == DType::F32 && y.dtype == DType::F32, op, "float32 tensors only");
  require(n < (int64_t(1) << 31), op, "input " + a.shape_str() + " too large for 32-bit indexing");
  auto partial_alias = [](const DeviceTensor& u, const DeviceTensor& v) {
    if (u.buffer != v.buffer || (u.offset == v.offset && u.bytes() == v.bytes())) return false;
    return u.offset < v.offset + v.bytes() && v.offset < u.offset + u.bytes();
  };
  require(!partial_alias(y, a) && !partial_alias(y, b), op, "output partially overlaps an input");
  const bool vec4 = n % 4 == 0 && a.offset % 16 == 0 && b.offset % 16 == 0 && y.offset % 16 == 0;
  const int per = 4;
  SpecConstants sc;
  sc.set(0, 64).set(1, vec4 ? 1 : 0).set(2, per);
  const Kernel& k = ctx.kernels().get("add", sc);
  const int64_t texels = vec4 ? n / 4 : n;
  struct {
    int32_t texels;
  } push{int32_t(texels)};
  const VkFormat fmt = vec4 ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT;
  cs.dispatch(k, {bind(a, fmt), bind(b, fmt), bind(y), bind(y)}, push, linear_groups(ctx, ceil_div(texels, per), 64),
              "add " + std::to_string(n));
}

}  // namespace r3::ops
