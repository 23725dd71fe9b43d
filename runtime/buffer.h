#pragma once
// Device buffers and device tensors. A Buffer is one VkBuffer with its own
// memory: host-visible and persistently mapped where the device memory is
// unified (lavapipe, integrated GPUs), device-local with staging copies
// otherwise. A DeviceTensor is a typed, shaped range of a Buffer.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/dtype.h"
#include "core/format.h"

namespace r3 {

class Context;

class Buffer {
 public:
  // Throws r3::Error naming `label` and the bytes needed when the device cannot
  // provide the memory (never crashes on out-of-memory).
  static std::shared_ptr<Buffer> create(Context& ctx, VkDeviceSize bytes, const std::string& label);
  ~Buffer();
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;

  VkBuffer handle() const { return buffer_; }
  VkDeviceSize size() const { return size_; }
  const std::string& label() const { return label_; }
  Context& context() const { return ctx_; }
  bool host_visible() const { return mapped_ != nullptr; }
  // The persistent mapping (host-visible memory only, else nullptr): large
  // uploads can be written in place instead of through a copy.
  std::byte* mapped_data() const { return static_cast<std::byte*>(mapped_); }

  void upload(const void* src, VkDeviceSize bytes, VkDeviceSize offset = 0);
  void download(void* dst, VkDeviceSize bytes, VkDeviceSize offset = 0) const;
  // Fills [offset, offset+bytes) with a repeated 32-bit pattern (e.g. NaN poison).
  void fill_u32(uint32_t pattern, VkDeviceSize offset = 0, VkDeviceSize bytes = VK_WHOLE_SIZE);

 private:
  Buffer(Context& ctx, std::string label) : ctx_(ctx), label_(std::move(label)) {}
  Context& ctx_;
  std::string label_;
  VkBuffer buffer_ = VK_NULL_HANDLE;
  VkDeviceMemory memory_ = VK_NULL_HANDLE;
  VkDeviceSize size_ = 0, allocated_ = 0;
  void* mapped_ = nullptr;
};

struct DeviceTensor {
  std::shared_ptr<Buffer> buffer;
  VkDeviceSize offset = 0;  // bytes into `buffer`
  std::vector<int64_t> shape;
  DType dtype = DType::F32;

  static DeviceTensor create(Context& ctx, std::vector<int64_t> shape, DType dtype, const std::string& label);
  static DeviceTensor from_floats(Context& ctx, std::vector<int64_t> shape, std::span<const float> values,
                                  const std::string& label);

  int64_t numel() const;
  VkDeviceSize bytes() const { return VkDeviceSize(numel()) * dtype_size(dtype); }
  int64_t dim(int i) const { return shape.at(size_t(i < 0 ? int(shape.size()) + i : i)); }
  std::string shape_str() const;
  bool valid() const { return buffer != nullptr; }

  void upload(std::span<const float> values);           // F32 tensors
  void upload_bytes(const void* data, size_t bytes);
  std::vector<float> download() const;                   // F32 (or F16 converted) values
  void poison();                                         // fill with NaN (tests: unwritten elements show)
  // A view of `shape` starting `element_offset` elements in (same buffer).
  DeviceTensor view(int64_t element_offset, std::vector<int64_t> new_shape) const;
};

}  // namespace r3
