#include "runtime/kernel.h"

#include <bit>
#include <chrono>

#include "runtime/context.h"
#include "runtime/vk_check.h"

namespace r3 {
namespace shaders {
const std::map<std::string, std::span<const uint32_t>>& registry();
}

std::span<const uint32_t> embedded_shader(const std::string& name) {
  auto& r = shaders::registry();
  auto it = r.find(name);
  return it == r.end() ? std::span<const uint32_t>{} : it->second;
}

std::vector<std::string> embedded_shader_names() {
  std::vector<std::string> out;
  for (auto& [k, v] : shaders::registry()) out.push_back(k);
  return out;
}

SpecConstants& SpecConstants::set_f(uint32_t id, float v) { return set_bits(id, std::bit_cast<uint32_t>(v)); }

std::string SpecConstants::key() const {
  std::string k;
  for (auto& [id, v] : values_) k += "," + std::to_string(id) + "=" + std::to_string(v);
  return k;
}


Kernel::Kernel(Context& ctx, const std::string& shader, const SpecConstants& spec) : ctx_(ctx), name_(shader) {
  auto t0 = std::chrono::steady_clock::now();
  auto code = embedded_shader(shader);
  if (code.empty()) throw Error("no embedded shader named '" + shader + "'");
  iface_ = reflect_spirv(code, shader);
  for (auto& [id, v] : spec.values())
    if (!iface_.spec_ids.count(id))
      throw Error("shader " + shader + " has no specialization constant with id " + std::to_string(id));
  if (iface_.push_constant_bytes > ctx.info().max_push_constants)
    throw Error("shader " + shader + " needs " + std::to_string(iface_.push_constant_bytes) +
                " bytes of push constants; the device allows " + std::to_string(ctx.info().max_push_constants));
  VkDevice dev = ctx.device();
  try {
    VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
    mi.codeSize = code.size_bytes();
    mi.pCode = code.data();
    R3_VK(vkCreateShaderModule(dev, &mi, nullptr, &module_));

    std::vector<VkDescriptorSetLayoutBinding> lb;
    for (auto& [b, info] : iface_.bindings) {
      VkDescriptorSetLayoutBinding x{};
      x.binding = b;
      x.descriptorType = descriptor_type_of(info.kind);
      x.descriptorCount = 1;
      x.stageFlags = VK_SHADER_STAGE_COMPUTE_BIT;
      lb.push_back(x);
    }
    VkDescriptorSetLayoutCreateInfo li{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
    li.bindingCount = uint32_t(lb.size());
    li.pBindings = lb.data();
    R3_VK(vkCreateDescriptorSetLayout(dev, &li, nullptr, &set_layout_));

    VkPushConstantRange pr{VK_SHADER_STAGE_COMPUTE_BIT, 0, iface_.push_constant_bytes};
    VkPipelineLayoutCreateInfo pli{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
    pli.setLayoutCount = 1;
    pli.pSetLayouts = &set_layout_;
    pli.pushConstantRangeCount = iface_.push_constant_bytes ? 1 : 0;
    pli.pPushConstantRanges = &pr;
    R3_VK(vkCreatePipelineLayout(dev, &pli, nullptr, &layout_));

    std::vector<VkSpecializationMapEntry> entries;
    std::vector<uint32_t> data;
    for (auto& [id, v] : spec.values()) {
      entries.push_back({id, uint32_t(data.size() * 4), 4});
      data.push_back(v);
    }
    VkSpecializationInfo si{uint32_t(entries.size()), entries.data(), data.size() * 4, data.data()};
    VkComputePipelineCreateInfo ci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
    ci.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
    ci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
    ci.stage.module = module_;
    ci.stage.pName = "main";
    ci.stage.pSpecializationInfo = entries.empty() ? nullptr : &si;
    ci.layout = layout_;
    R3_VK(vkCreateComputePipelines(dev, ctx.pipeline_cache(), 1, &ci, nullptr, &pipeline_));
  } catch (...) {
    release();
    throw;
  }
  create_ms_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

Kernel::~Kernel() { release(); }

void Kernel::release() {
  VkDevice dev = ctx_.device();
  if (pipeline_) vkDestroyPipeline(dev, pipeline_, nullptr);
  if (layout_) vkDestroyPipelineLayout(dev, layout_, nullptr);
  if (set_layout_) vkDestroyDescriptorSetLayout(dev, set_layout_, nullptr);
  if (module_) vkDestroyShaderModule(dev, module_, nullptr);
  pipeline_ = VK_NULL_HANDLE;
  layout_ = VK_NULL_HANDLE;
  set_layout_ = VK_NULL_HANDLE;
  module_ = VK_NULL_HANDLE;
}

const Kernel& KernelCache::get(const std::string& shader, const SpecConstants& spec) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::string key = shader + spec.key();
  auto it = kernels_.find(key);
  if (it != kernels_.end()) return *it->second;
  auto k = std::make_unique<Kernel>(ctx_, shader, spec);
  auto& ref = *k;
  create_ms_total_ += k->create_ms();
  kernels_.emplace(key, std::move(k));
  return ref;
}

}  // namespace r3
