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

Binding bind_optional(Context& ctx, const std::optional<DeviceTensor>& t, VkFormat texel_format) {
  return bind_optional(ctx, pointer_or_null(t), texel_format);
}

void require(bool cond, const std::string& op, const std::string& what) {
  if (!cond) throw Error(op + ": " + what);
}

void require_int32_indexing(const std::string& op, std::initializer_list<int64_t> counts, const std::string& what) {
  for (int64_t n : counts)
    if (n > kMaxInt32Index) throw Error(op + ": " + what + " too large for 32-bit indexing (" + std::to_string(n) + ")");
}

void require_float32(const std::string& op, std::initializer_list<const DeviceTensor*> tensors, const std::string& what) {
  for (const DeviceTensor* t : tensors)
    if (t && t->dtype != DType::F32)
      throw Error(op + ": " + what + " only, got " + dtype_name(t->dtype) + " " + t->shape_str());
}

bool overlaps(const DeviceTensor& a, const DeviceTensor& b) {
  return a.buffer == b.buffer && a.offset < b.offset + b.bytes() && b.offset < a.offset + a.bytes();
}

bool partially_overlaps(const DeviceTensor& a, const DeviceTensor& b) {
  return overlaps(a, b) && !(a.offset == b.offset && a.bytes() == b.bytes());
}

void require_no_partial_overlap(const std::string& op, const DeviceTensor& out,
                                std::initializer_list<const DeviceTensor*> inputs) {
  for (const DeviceTensor* in : inputs)
    if (in && partially_overlaps(out, *in)) throw Error(op + ": output partially overlaps an input");
}

void require_no_overlap(const std::string& op, const DeviceTensor& out, std::initializer_list<const DeviceTensor*> inputs) {
  for (const DeviceTensor* in : inputs)
    if (in && overlaps(out, *in)) throw Error(op + ": output overlaps an input");
}

}  // namespace r3::ops
