#include "runtime/ops/op_util.h"

#include "core/error.h"

namespace r3::ops {

std::array<uint32_t, 3> linear_groups(const Context& ctx, int64_t invocations, uint32_t local_size) {
  int64_t groups = std::max<int64_t>(1, (invocations + local_size - 1) / local_size);
  int64_t max_x = std::min<int64_t>(ctx.info().max_workgroup_count[0], 65535);
  if (groups <= max_x) return {uint32_t(groups), 1, 1};
  int64_t gy = (groups + max_x - 1) / max_x;
  if (gy > ctx.info().max_workgroup_count[1]) throw Error("dispatch of " + std::to_string(invocations) + " invocations is too large");
  return {uint32_t(max_x), uint32_t(gy), 1};
}

Binding bind_optional(Context& ctx, const DeviceTensor* t, VkFormat texel_format) {
  if (t) return bind(*t, texel_format);
  auto& d = ctx.dummy_buffer();
  return Binding{d, 0, d->size(), texel_format};
}

void require(bool cond, const std::string& op, const std::string& what) {
  if (!cond) throw Error(op + ": " + what);
}

}  // namespace r3::ops
