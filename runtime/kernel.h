#pragma once
// A compute kernel: an embedded SPIR-V module (shaders/NAME.comp) specialised
// with constants (tile sizes, workgroup size...), with its pipeline, layouts and
// reflected interface. Kernels are created once per (shader, constants) and
// cached by the Context.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "runtime/spirv_reflect.h"

namespace r3 {

class Context;

// A C++ mirror of a shader's `layout(push_constant)` block. The blocks hold
// 32-bit scalars only, so a standard-layout struct of int32_t / float members
// in the same order has the block's layout: no padding, 4-byte aligned. The
// byte size is also checked against the shader's reflected block at every
// dispatch (CommandStream::dispatch) and, for every shader, by test_runtime.
template <class T>
concept PushConstantBlock = std::is_standard_layout_v<T> && std::is_trivially_copyable_v<T> && alignof(T) == 4 &&
                            sizeof(T) % 4 == 0;

// A shader's specialization constant ids, as `enum class <Shader>Spec : uint32_t`.
template <class T>
concept SpecId = std::is_enum_v<T> && std::is_same_v<std::underlying_type_t<T>, uint32_t>;

// Specialization constants by constant_id (32-bit values: int, uint, bool or float bits).
// Op code names ids through its shader's SpecId enum; the raw-id setters
// remain for runtime tests.
class SpecConstants {
 public:
  SpecConstants& set(uint32_t id, int32_t v) { return set_bits(id, uint32_t(v)); }
  SpecConstants& set_u(uint32_t id, uint32_t v) { return set_bits(id, v); }
  SpecConstants& set_f(uint32_t id, float v);
  template <SpecId Id>
  SpecConstants& set(Id id, int32_t v) { return set(uint32_t(id), v); }


  const std::map<uint32_t, uint32_t>& values() const { return values_; }
  std::string key() const;

 private:
  SpecConstants& set_bits(uint32_t id, uint32_t v) {
    values_[id] = v;
    return *this;
  }
  std::map<uint32_t, uint32_t> values_;
};

class Kernel {
 public:
  Kernel(Context& ctx, const std::string& shader, const SpecConstants& spec);
  ~Kernel();
  Kernel(const Kernel&) = delete;
  Kernel& operator=(const Kernel&) = delete;

  const std::string& name() const { return name_; }
  const ShaderInterface& interface() const { return iface_; }
  VkPipeline pipeline() const { return pipeline_; }
  VkPipelineLayout layout() const { return layout_; }
  VkDescriptorSetLayout set_layout() const { return set_layout_; }
  double create_ms() const { return create_ms_; }

 private:
  void release();
  Context& ctx_;
  std::string name_;
  ShaderInterface iface_;
  VkShaderModule module_ = VK_NULL_HANDLE;
  VkDescriptorSetLayout set_layout_ = VK_NULL_HANDLE;
  VkPipelineLayout layout_ = VK_NULL_HANDLE;
  VkPipeline pipeline_ = VK_NULL_HANDLE;
  double create_ms_ = 0;
};

class KernelCache {
 public:
  explicit KernelCache(Context& ctx) : ctx_(ctx) {}
  // Throws r3::Error if no shader of that name is embedded.
  const Kernel& get(const std::string& shader, const SpecConstants& spec = {});
  size_t size() const { return kernels_.size(); }
  // Pipeline creation (the driver's shader compile) so far: milliseconds and count.
  double create_ms_total() const { return create_ms_total_; }


 private:
  Context& ctx_;
  std::mutex mutex_;
  std::map<std::string, std::unique_ptr<Kernel>> kernels_;
  double create_ms_total_ = 0;
};

// The embedded SPIR-V of shaders/NAME.comp (empty if there is none).
std::span<const uint32_t> embedded_shader(const std::string& name);
std::vector<std::string> embedded_shader_names();

}  // namespace r3
