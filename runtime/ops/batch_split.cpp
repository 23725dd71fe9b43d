#include "runtime/ops/batch_split.h"

#include <atomic>

#include "core/error.h"

namespace r3::ops {

namespace {
std::atomic<VkDeviceSize> g_max_binding_override{0};
}

void set_max_binding_bytes_for_testing(VkDeviceSize bytes) { g_max_binding_override = bytes; }

bool needs_batch_split(const Context& ctx, int64_t B, std::initializer_list<const DeviceTensor*> tensors) {
  if (B <= 1) return false;
  const VkDeviceSize override_bytes = g_max_binding_override;
  const VkDeviceSize limit = override_bytes ? override_bytes : ctx.info().max_storage_buffer_range;
  // Inputs are read through texel buffers, whose element limit can be the
  // tighter one (2^27 texels on many GPUs).
  const int64_t max_texels = ctx.info().max_texel_buffer_elements;
  for (const DeviceTensor* t : tensors)
    if (t && (t->bytes() > limit || (max_texels > 0 && t->numel() > max_texels))) return true;
  return false;
}

DeviceTensor batch_item(const DeviceTensor& t, int64_t b) {
  if (t.shape.empty() || b < 0 || b >= t.shape[0]) throw Error("batch item " + std::to_string(b) + " of " + t.shape_str());
  std::vector<int64_t> shape = t.shape;
  shape[0] = 1;
  return t.view(b * (t.numel() / t.shape[0]), std::move(shape));
}

}  // namespace r3::ops
