#pragma once
// Helpers shared by the op wrappers in runtime/ops/.
#include <array>
#include <cstdint>
#include <string>

#include "runtime/command_stream.h"
#include "runtime/context.h"

namespace r3::ops {

inline uint32_t ceil_div(int64_t a, int64_t b) { return uint32_t((a + b - 1) / b); }

// Workgroup counts for `invocations` threads in groups of `local_size`, folded
// into 2D when the 1D count would pass the device limit (shaders recover the
// linear index from gl_GlobalInvocationID.x + .y * gl_NumWorkGroups.x * local).
std::array<uint32_t, 3> linear_groups(const Context& ctx, int64_t invocations, uint32_t local_size);

// Binding for an optional input: the tensor, or the context's dummy buffer.
Binding bind_optional(Context& ctx, const DeviceTensor* t, VkFormat texel_format = VK_FORMAT_R32_SFLOAT);

// Throws r3::Error "<op>: <what> ..." when `cond` is false.
void require(bool cond, const std::string& op, const std::string& what);

}  // namespace r3::ops
