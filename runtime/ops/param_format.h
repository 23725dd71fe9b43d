#pragma once
// Weights and biases may be stored as float16 on the device (the full models
// do not fit in fp32): texel-buffer views of them read float32 either way.
#include <vulkan/vulkan.h>

#include "runtime/buffer.h"

namespace r3::ops {

inline bool is_param_dtype(const DeviceTensor& t) { return t.dtype == DType::F32 || t.dtype == DType::F16; }
inline bool is_param_dtype(const DeviceTensor* t) { return !t || is_param_dtype(*t); }

// R32F / R16F texels (one value), or RGBA32F / RGBA16F texels (four values).
inline VkFormat param_texel_format(const DeviceTensor& t, bool vec4 = false) {
  if (t.dtype == DType::F16) return vec4 ? VK_FORMAT_R16G16B16A16_SFLOAT : VK_FORMAT_R16_SFLOAT;
  return vec4 ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT;
}
inline VkFormat param_texel_format(const DeviceTensor* t) { return t ? param_texel_format(*t) : VK_FORMAT_R32_SFLOAT; }

}  // namespace r3::ops
