#pragma once
// Batched NCHW ops whose tensors exceed one binding (maxStorageBufferRange,
// 128 MiB on lavapipe: the DPT head's full-resolution features are ~100 MB per
// image) are recorded as one dispatch per batch item on views of the tensors.
#include <initializer_list>

#include "runtime/buffer.h"
#include "runtime/context.h"

namespace r3::ops {

// True when B > 1 and one of the (non-null) tensors is larger than a binding
// may be (the device's maxStorageBufferRange or the override below, or more
// elements than maxTexelBufferElements).
bool needs_batch_split(const Context& ctx, int64_t B, std::initializer_list<const DeviceTensor*> tensors);

// Tests: split above `bytes` instead of the device limit (0 restores the device limit).
void set_max_binding_bytes_for_testing(VkDeviceSize bytes);

// Item b of a tensor whose first dimension is the batch, as a view of shape [1, ...].
DeviceTensor batch_item(const DeviceTensor& t, int64_t b);

}  // namespace r3::ops
