#pragma once
// Elementwise ops on float32 tensors.
#include "runtime/command_stream.h"

namespace r3::ops {

// y = a + b; a, b and y have the same element count (shapes may differ only in
// how the same count is viewed, e.g. [B*N, C] and [B, N, C]). y may alias
// neither a nor b partially; y == a or y == b exactly (in place) is allowed.
void record_add(CommandStream& cs, const DeviceTensor& a, const DeviceTensor& b,
                const DeviceTensor& y);

}  // namespace r3::ops
