#pragma once
// Helpers shared by the op wrappers in runtime/ops/: dispatch sizes, optional
// bindings, and the argument checks every op repeats (32-bit indexing,
// float32-only tensors, output/input overlap).
#include <array>
#include <cstdint>
#include <initializer_list>
#include <optional>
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
Binding bind_optional(Context& ctx, const std::optional<DeviceTensor>& t, VkFormat texel_format = VK_FORMAT_R32_SFLOAT);

// The tensor an optional holds, or null (for the checks below).
inline const DeviceTensor* pointer_or_null(const std::optional<DeviceTensor>& t) { return t ? &*t : nullptr; }

// Throws r3::Error "<op>: <what> ..." when `cond` is false.
void require(bool cond, const std::string& op, const std::string& what);

// Shaders index with int: every count (elements, tiles) must stay below 2^31.
// Throws "<op>: <what> too large for 32-bit indexing (<count>)" otherwise.
constexpr int64_t kMaxInt32Index = (int64_t(1) << 31) - 1;
void require_int32_indexing(const std::string& op, std::initializer_list<int64_t> counts,
                            const std::string& what = "tensor");

// Throws "<op>: <what> only, got <dtype> <shape>" unless every non-null tensor is float32.
void require_float32(const std::string& op, std::initializer_list<const DeviceTensor*> tensors,
                     const std::string& what = "float32 tensors");

// Byte ranges of the same buffer that share at least one byte.
bool overlaps(const DeviceTensor& a, const DeviceTensor& b);
// Overlapping, but not the very same range: an in-place op (y == x) is fine,
// a shifted view of its input is not (invocations would read values others wrote).
bool partially_overlaps(const DeviceTensor& a, const DeviceTensor& b);
// Throws "<op>: output partially overlaps an input" when `out` partially overlaps one of `inputs`.
void require_no_partial_overlap(const std::string& op, const DeviceTensor& out,
                                std::initializer_list<const DeviceTensor*> inputs);
// Throws "<op>: output overlaps an input" when `out` shares any byte with one of `inputs`.
void require_no_overlap(const std::string& op, const DeviceTensor& out, std::initializer_list<const DeviceTensor*> inputs);

}  // namespace r3::ops
