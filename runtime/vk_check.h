#pragma once
// Vulkan result checking: a failed call throws r3::Error naming the call and the result.
#include <vulkan/vulkan.h>

#include <string>

#include "core/error.h"

namespace r3 {

const char* vk_result_name(VkResult r);

inline void vk_check(VkResult r, const char* what) {
  if (r != VK_SUCCESS) throw Error(std::string(what) + " failed: " + vk_result_name(r));
}

}  // namespace r3

#define R3_VK(call) ::r3::vk_check((call), #call)
