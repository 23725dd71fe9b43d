#pragma once
// Just enough SPIR-V reflection to validate what the host binds against what a
// compute shader declares: descriptor bindings (kind, set, read/write), the
// push-constant block size and the specialization constant ids.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <map>
#include <set>
#include <span>
#include <string>

namespace r3 {

enum class BindingKind { StorageBuffer, UniformBuffer, UniformTexelBuffer, StorageTexelBuffer };
const char* binding_kind_name(BindingKind k);
VkDescriptorType descriptor_type_of(BindingKind k);

struct ShaderBinding {
  BindingKind kind = BindingKind::StorageBuffer;
  bool writable = false;  // the shader may write through it (no NonWritable decoration)
  bool readable = true;   // no NonReadable decoration
};

struct ShaderInterface {
  std::map<uint32_t, ShaderBinding> bindings;  // set 0 only (other sets are refused)
  uint32_t push_constant_bytes = 0;
  std::set<uint32_t> spec_ids;
};

// Throws r3::Error (naming `name`) on malformed SPIR-V or unsupported declarations.
ShaderInterface reflect_spirv(std::span<const uint32_t> code, const std::string& name);

}  // namespace r3
