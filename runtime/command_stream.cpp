#include "runtime/command_stream.h"

#include <chrono>
#include <cstring>
#include <deque>
#include <map>

#include "runtime/context.h"
#include "runtime/vk_check.h"

namespace r3 {
namespace {

uint32_t texel_bytes(VkFormat f) {
  switch (f) {
    case VK_FORMAT_R32G32B32A32_SFLOAT: case VK_FORMAT_R32G32B32A32_UINT: case VK_FORMAT_R32G32B32A32_SINT: return 16;
    case VK_FORMAT_R32G32_SFLOAT: case VK_FORMAT_R16G16B16A16_SFLOAT: case VK_FORMAT_R32G32_UINT: return 8;
    case VK_FORMAT_R32_SFLOAT: case VK_FORMAT_R32_UINT: case VK_FORMAT_R32_SINT: case VK_FORMAT_R16G16_SFLOAT: return 4;
    case VK_FORMAT_R16_SFLOAT: return 2;
    default: return 0;
  }
}

struct Access {
  VkBuffer buffer;
  VkDeviceSize begin, end;
  bool write;
};

bool conflicts(const Access& a, const Access& b) {
  return a.buffer == b.buffer && a.begin < b.end && b.begin < a.end && (a.write || b.write);
}


}  // namespace

Binding bind(const DeviceTensor& t, VkFormat texel_format) {
  if (!t.buffer) throw Error("binding an empty tensor");
  return Binding{t.buffer, t.offset, std::max<VkDeviceSize>(t.bytes(), 4), texel_format};
}

CommandStream::CommandStream(Context& ctx, bool profile, std::vector<DispatchTiming>* profile_sink)
    : ctx_(ctx), profile_(profile && ctx.info().timestamps), profile_sink_(profile_sink) {
  VkDevice dev = ctx.device();
  VkCommandPoolCreateInfo pi{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
  pi.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  pi.queueFamilyIndex = ctx.queue_family();
  R3_VK(vkCreateCommandPool(dev, &pi, nullptr, &pool_));
  VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
  ai.commandPool = pool_;
  ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  ai.commandBufferCount = 1;
  VkFenceCreateInfo fi{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
  if (vkAllocateCommandBuffers(dev, &ai, &cb_) != VK_SUCCESS || vkCreateFence(dev, &fi, nullptr, &fence_) != VK_SUCCESS) {
    vkDestroyCommandPool(dev, pool_, nullptr);
    throw Error("cannot create a command buffer");
  }
}

CommandStream::~CommandStream() {
  VkDevice dev = ctx_.device();
  vkDestroyFence(dev, fence_, nullptr);
  vkDestroyCommandPool(dev, pool_, nullptr);
}

void CommandStream::dispatch(const Kernel& kernel, std::vector<Binding> bindings, const void* push,
                             uint32_t push_bytes, std::array<uint32_t, 3> groups, std::string label) {
  const auto& iface = kernel.interface();
  const auto& info = ctx_.info();
  const std::string& kn = kernel.name();
  if (bindings.size() != iface.bindings.size())
    throw Error("kernel " + kn + " declares " + std::to_string(iface.bindings.size()) + " bindings, " +
                std::to_string(bindings.size()) + " given");
  size_t i = 0;
  for (auto& [slot, decl] : iface.bindings) {
    if (slot != i) throw Error("kernel " + kn + ": bindings must be numbered 0..n-1");
    const Binding& b = bindings[i++];
    auto where = [&] { return "kernel " + kn + " binding " + std::to_string(slot) + " (" + binding_kind_name(decl.kind) + ")"; };
    if (!b.buffer) throw Error(where() + ": no buffer");
    if (b.range == 0 || b.offset + b.range > b.buffer->size())
      throw Error(where() + ": range [" + std::to_string(b.offset) + ", +" + std::to_string(b.range) +
                  ") outside buffer '" + b.buffer->label() + "'");
    if (decl.kind == BindingKind::StorageBuffer) {
      if (b.range > info.max_storage_buffer_range)
        throw Error(where() + ": " + std::to_string(b.range) + " bytes of '" + b.buffer->label() +
                    "' exceed the device's storage binding limit of " + std::to_string(info.max_storage_buffer_range));
      if (b.offset % info.min_storage_offset_alignment)
        throw Error(where() + ": offset " + std::to_string(b.offset) + " not aligned to " +
                    std::to_string(info.min_storage_offset_alignment));
    } else if (decl.kind == BindingKind::UniformTexelBuffer || decl.kind == BindingKind::StorageTexelBuffer) {
      uint32_t tb = texel_bytes(b.texel_format);
      if (!tb) throw Error(where() + ": unsupported texel format");
      if (b.range / tb > info.max_texel_buffer_elements)
        throw Error(where() + ": " + std::to_string(b.range / tb) + " texels of '" + b.buffer->label() +
                    "' exceed the device's limit of " + std::to_string(info.max_texel_buffer_elements));
      if (b.offset % std::max<VkDeviceSize>(info.min_texel_offset_alignment, 1))
        throw Error(where() + ": offset " + std::to_string(b.offset) + " not aligned to " +
                    std::to_string(info.min_texel_offset_alignment));
    } else {
      throw Error(where() + ": uniform buffers are not supported by the runtime");
    }
  }
  if (push_bytes != iface.push_constant_bytes)
    throw Error("kernel " + kn + " declares " + std::to_string(iface.push_constant_bytes) +
                " bytes of push constants, " + std::to_string(push_bytes) + " given");
  for (int d = 0; d < 3; ++d)
    if (groups[size_t(d)] == 0 || groups[size_t(d)] > info.max_workgroup_count[d])
      throw Error("kernel " + kn + ": workgroup count " + std::to_string(groups[size_t(d)]) + " in dimension " +
                  std::to_string(d) + " outside [1, " + std::to_string(info.max_workgroup_count[d]) + "]");
  Op op;
  op.kernel = &kernel;
  op.bindings = std::move(bindings);
  op.push.assign(static_cast<const uint8_t*>(push), static_cast<const uint8_t*>(push) + push_bytes);
  op.groups = groups;
  op.label = label.empty() ? kn : std::move(label);
  ops_.push_back(std::move(op));
}

void CommandStream::copy(const DeviceTensor& src, const DeviceTensor& dst) {
  if (src.bytes() != dst.bytes())
    throw Error("copy of " + src.shape_str() + " into " + dst.shape_str() + ": byte sizes differ");
  if (src.bytes() == 0) return;
  Op op;
  op.bindings = {Binding{src.buffer, src.offset, src.bytes()}, Binding{dst.buffer, dst.offset, dst.bytes()}};
  op.label = "copy";
  ops_.push_back(std::move(op));
}

void CommandStream::submit_and_wait() {
  timings_.clear();
  last_barriers_ = 0;
  if (ops_.empty()) return;
  auto t0 = std::chrono::steady_clock::now();
  VkDevice dev = ctx_.device();

  // Descriptor pool sized exactly for this batch.
  std::map<VkDescriptorType, uint32_t> counts;
  uint32_t sets = 0;
  for (auto& op : ops_) {
    if (!op.kernel) continue;
    ++sets;
    for (auto& [slot, decl] : op.kernel->interface().bindings) ++counts[descriptor_type_of(decl.kind)];
  }
  VkDescriptorPool dpool = VK_NULL_HANDLE;
  VkQueryPool qpool = VK_NULL_HANDLE;
  std::deque<VkBufferView> views;  // stable addresses for the descriptor writes
  auto cleanup = [&] {
    for (auto v : views) vkDestroyBufferView(dev, v, nullptr);
    if (dpool) vkDestroyDescriptorPool(dev, dpool, nullptr);
    if (qpool) vkDestroyQueryPool(dev, qpool, nullptr);
  };
  try {
    std::vector<VkDescriptorSet> dsets(sets);
    if (sets) {
      std::vector<VkDescriptorPoolSize> sizes;
      for (auto& [t, n] : counts) sizes.push_back({t, n});
      VkDescriptorPoolCreateInfo pi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
      pi.maxSets = sets;
      pi.poolSizeCount = uint32_t(sizes.size());
      pi.pPoolSizes = sizes.data();
      R3_VK(vkCreateDescriptorPool(dev, &pi, nullptr, &dpool));
      std::vector<VkDescriptorSetLayout> layouts;
      for (auto& op : ops_)
        if (op.kernel) layouts.push_back(op.kernel->set_layout());
      VkDescriptorSetAllocateInfo ai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
      ai.descriptorPool = dpool;
      ai.descriptorSetCount = sets;
      ai.pSetLayouts = layouts.data();
      R3_VK(vkAllocateDescriptorSets(dev, &ai, dsets.data()));

      std::vector<VkWriteDescriptorSet> writes;
      std::deque<VkDescriptorBufferInfo> buf_infos;
      size_t s = 0;
      for (auto& op : ops_) {
        if (!op.kernel) continue;
        size_t i = 0;
        for (auto& [slot, decl] : op.kernel->interface().bindings) {
          const Binding& b = op.bindings[i++];
          VkWriteDescriptorSet w{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
          w.dstSet = dsets[s];
          w.dstBinding = slot;
          w.descriptorCount = 1;
          w.descriptorType = descriptor_type_of(decl.kind);
          if (decl.kind == BindingKind::StorageBuffer) {
            buf_infos.push_back({b.buffer->handle(), b.offset, b.range});
            w.pBufferInfo = &buf_infos.back();
          } else {
            uint32_t tb = texel_bytes(b.texel_format);
            VkBufferViewCreateInfo vi{VK_STRUCTURE_TYPE_BUFFER_VIEW_CREATE_INFO};
            vi.buffer = b.buffer->handle();
            vi.format = b.texel_format;
            vi.offset = b.offset;
            vi.range = b.range / tb * tb;
            VkBufferView v;
            R3_VK(vkCreateBufferView(dev, &vi, nullptr, &v));
            views.push_back(v);
            w.pTexelBufferView = &views.back();
          }
          writes.push_back(w);
        }
        ++s;
      }
      vkUpdateDescriptorSets(dev, uint32_t(writes.size()), writes.data(), 0, nullptr);
    }

    if (profile_) {
      VkQueryPoolCreateInfo qi{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
      qi.queryType = VK_QUERY_TYPE_TIMESTAMP;
      qi.queryCount = uint32_t(ops_.size() + 1);
      R3_VK(vkCreateQueryPool(dev, &qi, nullptr, &qpool));
    }

    R3_VK(vkResetCommandBuffer(cb_, 0));
    VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
    bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
    R3_VK(vkBeginCommandBuffer(cb_, &bi));
    if (qpool) {
      vkCmdResetQueryPool(cb_, qpool, 0, uint32_t(ops_.size() + 1));
      vkCmdWriteTimestamp(cb_, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, qpool, 0);
    }
    std::vector<Access> since_barrier;
    size_t s = 0;
    for (size_t oi = 0; oi < ops_.size(); ++oi) {
      const Op& op = ops_[oi];
      std::vector<Access> acc;
      if (op.kernel) {
        size_t i = 0;
        for (auto& [slot, decl] : op.kernel->interface().bindings) {
          const Binding& b = op.bindings[i++];
          acc.push_back({b.buffer->handle(), b.offset, b.offset + b.range, decl.writable});
        }
      } else {
        acc.push_back({op.bindings[0].buffer->handle(), op.bindings[0].offset,
                       op.bindings[0].offset + op.bindings[0].range, false});
        acc.push_back({op.bindings[1].buffer->handle(), op.bindings[1].offset,
                       op.bindings[1].offset + op.bindings[1].range, true});
      }
      bool hazard = false;
      for (auto& a : acc)
        for (auto& p : since_barrier) hazard |= conflicts(a, p);
      if (hazard) {
        VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
        mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
        mb.dstAccessMask = VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_READ_BIT |
                           VK_ACCESS_TRANSFER_WRITE_BIT;
        VkPipelineStageFlags st = VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT;
        vkCmdPipelineBarrier(cb_, st, st, 0, 1, &mb, 0, nullptr, 0, nullptr);
        since_barrier.clear();
        ++last_barriers_;
      }
      since_barrier.insert(since_barrier.end(), acc.begin(), acc.end());
      if (op.kernel) {
        vkCmdBindPipeline(cb_, VK_PIPELINE_BIND_POINT_COMPUTE, op.kernel->pipeline());
        vkCmdBindDescriptorSets(cb_, VK_PIPELINE_BIND_POINT_COMPUTE, op.kernel->layout(), 0, 1, &dsets[s++], 0,
                                nullptr);
        if (!op.push.empty())
          vkCmdPushConstants(cb_, op.kernel->layout(), VK_SHADER_STAGE_COMPUTE_BIT, 0, uint32_t(op.push.size()),
                             op.push.data());
        vkCmdDispatch(cb_, op.groups[0], op.groups[1], op.groups[2]);
      } else {
        VkBufferCopy c{op.bindings[0].offset, op.bindings[1].offset, op.bindings[0].range};
        vkCmdCopyBuffer(cb_, op.bindings[0].buffer->handle(), op.bindings[1].buffer->handle(), 1, &c);
      }
      if (qpool) vkCmdWriteTimestamp(cb_, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, qpool, uint32_t(oi + 1));
    }
    // Make every device write visible to host reads after the fence.
    VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
    mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
    mb.dstAccessMask = VK_ACCESS_HOST_READ_BIT;
    vkCmdPipelineBarrier(cb_, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT,
                         VK_PIPELINE_STAGE_HOST_BIT, 0, 1, &mb, 0, nullptr, 0, nullptr);
    R3_VK(vkEndCommandBuffer(cb_));

    ctx_.submit_and_wait(cb_, fence_);


    if (qpool) {
      std::vector<uint64_t> ts(ops_.size() + 1);
      R3_VK(vkGetQueryPoolResults(dev, qpool, 0, uint32_t(ts.size()), ts.size() * 8, ts.data(), 8,
                                  VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT));
      for (size_t i = 0; i < ops_.size(); ++i)
        timings_.push_back({ops_[i].label, double(ts[i + 1] - ts[i]) * ctx_.info().timestamp_period_ns * 1e-6});
      if (profile_sink_) profile_sink_->insert(profile_sink_->end(), timings_.begin(), timings_.end());
    }
  } catch (...) {
    cleanup();
    ops_.clear();
    throw;
  }
  cleanup();
  ops_.clear();
  last_submit_ms_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace r3
