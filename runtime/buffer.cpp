#include "runtime/buffer.h"

#include <cstring>
#include <sstream>

#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "core/format.h"
#include "runtime/context.h"
#include "runtime/vk_check.h"

namespace r3 {
namespace {

constexpr VkBufferUsageFlags kUsage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_UNIFORM_TEXEL_BUFFER_BIT |
                                      VK_BUFFER_USAGE_STORAGE_TEXEL_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_SRC_BIT |
                                      VK_BUFFER_USAGE_TRANSFER_DST_BIT;

// A host-visible buffer for copies to and from device-local memory.
struct Staging {
  VkDevice dev;
  VkBuffer buf = VK_NULL_HANDLE;
  VkDeviceMemory mem = VK_NULL_HANDLE;
  void* ptr = nullptr;
  Staging(Context& ctx, VkDeviceSize bytes) : dev(ctx.device()) {
    VkBufferCreateInfo bi{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
    bi.size = bytes;
    bi.usage = VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT;
    R3_VK(vkCreateBuffer(dev, &bi, nullptr, &buf));
    VkMemoryRequirements req;
    vkGetBufferMemoryRequirements(dev, buf, &req);
    VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
    ai.allocationSize = req.size;
    ai.memoryTypeIndex = ctx.staging_memory_type();
    if (vkAllocateMemory(dev, &ai, nullptr, &mem) != VK_SUCCESS) {
      vkDestroyBuffer(dev, buf, nullptr);
      throw Error("out of host memory for a " + format_mib(bytes) + " staging buffer");
    }
    vkBindBufferMemory(dev, buf, mem, 0);
    R3_VK(vkMapMemory(dev, mem, 0, VK_WHOLE_SIZE, 0, &ptr));
  }
  ~Staging() {
    vkDestroyBuffer(dev, buf, nullptr);
    vkFreeMemory(dev, mem, nullptr);
  }
};

// Unified memory (lavapipe: plain host memory) is first touched when a buffer
// is written. With 4 KiB pages that costs ~1.4 s per 256 MiB on our VMs (page
// faults), with transparent huge pages ~40 ms: ask for them on the 2 MiB
// aligned interior of large mappings. Advice only; failures are ignored.
void advise_huge_pages(void* p, VkDeviceSize bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr uintptr_t kHuge = uintptr_t(2) << 20;
  if (bytes < 2 * kHuge) return;
  const uintptr_t begin = (reinterpret_cast<uintptr_t>(p) + kHuge - 1) & ~(kHuge - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(p) + bytes) & ~(kHuge - 1);
  if (end > begin) (void)madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)p, (void)bytes;
#endif
}

}  // namespace

std::shared_ptr<Buffer> Buffer::create(Context& ctx, VkDeviceSize bytes, const std::string& label) {
  const auto& info = ctx.info();
  bytes = std::max<VkDeviceSize>(16, (bytes + 15) & ~VkDeviceSize(15));
  if (info.max_allocation_size && bytes > info.max_allocation_size)
    throw OutOfDeviceMemory("out of device memory: buffer '" + label + "' needs " + format_mib(bytes) +
                ", more than the device's largest allocation (" + format_mib(info.max_allocation_size) + ")");
  if (ctx.allocated_bytes() + bytes > ctx.heap_budget())
    throw OutOfDeviceMemory("out of device memory: buffer '" + label + "' needs " + format_mib(bytes) + " with " +
                format_mib(ctx.allocated_bytes()) + " of the " + format_mib(ctx.heap_budget()) + " heap in use");
  std::shared_ptr<Buffer> b(new Buffer(ctx, label));
  VkDevice dev = ctx.device();
  VkBufferCreateInfo bi{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  bi.size = bytes;
  bi.usage = kUsage;
  R3_VK(vkCreateBuffer(dev, &bi, nullptr, &b->buffer_));
  VkMemoryRequirements req;
  vkGetBufferMemoryRequirements(dev, b->buffer_, &req);
  if (!(req.memoryTypeBits & (1u << ctx.device_memory_type())))
    throw Error("buffer '" + label + "': the device memory type cannot hold storage buffers");
  VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  ai.allocationSize = req.size;
  ai.memoryTypeIndex = ctx.device_memory_type();
  VkResult r = vkAllocateMemory(dev, &ai, nullptr, &b->memory_);
  if (r == VK_ERROR_OUT_OF_DEVICE_MEMORY || r == VK_ERROR_OUT_OF_HOST_MEMORY)
    throw OutOfDeviceMemory("out of device memory: buffer '" + label + "' needs " + format_mib(bytes) + " with " +
                format_mib(ctx.allocated_bytes()) + " in use (" + vk_result_name(r) + ")");
  vk_check(r, "vkAllocateMemory");
  b->allocated_ = req.size;
  ctx.note_alloc(req.size);
  R3_VK(vkBindBufferMemory(dev, b->buffer_, b->memory_, 0));
  b->size_ = bytes;
  if (ctx.device_memory_host_visible()) {
    R3_VK(vkMapMemory(dev, b->memory_, 0, VK_WHOLE_SIZE, 0, &b->mapped_));
    advise_huge_pages(b->mapped_, bytes);
  }
  return b;
}

Buffer::~Buffer() {
  VkDevice dev = ctx_.device();
  if (mapped_) vkUnmapMemory(dev, memory_);
  if (buffer_) vkDestroyBuffer(dev, buffer_, nullptr);
  if (memory_) {
    vkFreeMemory(dev, memory_, nullptr);
    ctx_.note_free(allocated_);
  }
}

void Buffer::upload(const void* src, VkDeviceSize bytes, VkDeviceSize offset) {
  if (offset + bytes > size_)
    throw Error("upload of " + std::to_string(bytes) + " bytes at " + std::to_string(offset) + " overruns buffer '" +
                label_ + "' of " + std::to_string(size_));
  if (bytes == 0) return;
  if (mapped_) {
    std::memcpy(static_cast<char*>(mapped_) + offset, src, bytes);
    return;
  }
  Staging st(ctx_, bytes);
  std::memcpy(st.ptr, src, bytes);
  ctx_.run_one_shot([&](VkCommandBuffer cb) {
    VkBufferCopy c{0, offset, bytes};
    vkCmdCopyBuffer(cb, st.buf, buffer_, 1, &c);
  });
}

void Buffer::download(void* dst, VkDeviceSize bytes, VkDeviceSize offset) const {
  if (offset + bytes > size_)
    throw Error("download of " + std::to_string(bytes) + " bytes at " + std::to_string(offset) +
                " overruns buffer '" + label_ + "'");
  if (bytes == 0) return;
  if (mapped_) {
    std::memcpy(dst, static_cast<const char*>(mapped_) + offset, bytes);
    return;
  }
  Staging st(ctx_, bytes);
  ctx_.run_one_shot([&](VkCommandBuffer cb) {
    VkBufferCopy c{offset, 0, bytes};
    vkCmdCopyBuffer(cb, buffer_, st.buf, 1, &c);
  });
  std::memcpy(dst, st.ptr, bytes);
}

void Buffer::fill_u32(uint32_t pattern, VkDeviceSize offset, VkDeviceSize bytes) {
  if (bytes == VK_WHOLE_SIZE) bytes = size_ - offset;
  if (offset % 4 || bytes % 4 || offset + bytes > size_) throw Error("fill of buffer '" + label_ + "' out of range");
  if (mapped_) {
    auto* p = reinterpret_cast<uint32_t*>(static_cast<char*>(mapped_) + offset);
    for (VkDeviceSize i = 0; i < bytes / 4; ++i) p[i] = pattern;
    return;
  }
  ctx_.run_one_shot([&](VkCommandBuffer cb) { vkCmdFillBuffer(cb, buffer_, offset, bytes, pattern); });
}

int64_t DeviceTensor::numel() const { return shape_numel(shape); }

std::string DeviceTensor::shape_str() const { return shape_string(shape); }

DeviceTensor DeviceTensor::create(Context& ctx, std::vector<int64_t> shape, DType dtype, const std::string& label) {
  DeviceTensor t;
  t.shape = std::move(shape);
  t.dtype = dtype;
  for (auto d : t.shape)
    if (d < 0) throw Error("tensor '" + label + "': negative dimension in " + t.shape_str());
  t.buffer = Buffer::create(ctx, t.bytes(), label);
  return t;
}

DeviceTensor DeviceTensor::from_floats(Context& ctx, std::vector<int64_t> shape, std::span<const float> values,
                                       const std::string& label) {
  DeviceTensor t = create(ctx, std::move(shape), DType::F32, label);
  t.upload(values);
  return t;
}

void DeviceTensor::upload(std::span<const float> values) {
  if (dtype == DType::F32) {
    if (int64_t(values.size()) != numel())
      throw Error("upload to '" + buffer->label() + "': " + std::to_string(values.size()) + " values for shape " +
                  shape_str());
    buffer->upload(values.data(), values.size_bytes(), offset);
  } else if (dtype == DType::F16) {
    if (int64_t(values.size()) != numel()) throw Error("upload to '" + buffer->label() + "': size mismatch");
    std::vector<uint16_t> h(values.size());
    for (size_t i = 0; i < h.size(); ++i) h[i] = float_to_half(values[i]);
    buffer->upload(h.data(), h.size() * 2, offset);
  } else {
    throw Error("upload of floats to a " + std::string(dtype_name(dtype)) + " tensor");
  }
}

void DeviceTensor::upload_bytes(const void* data, size_t n) {
  if (n != bytes()) throw Error("upload to '" + buffer->label() + "': byte count does not match " + shape_str());
  buffer->upload(data, n, offset);
}

std::vector<float> DeviceTensor::download() const {
  std::vector<float> out(static_cast<size_t>(numel()));
  if (dtype == DType::F32) {
    buffer->download(out.data(), bytes(), offset);
  } else if (dtype == DType::F16) {
    std::vector<uint16_t> h(out.size());
    buffer->download(h.data(), bytes(), offset);
    for (size_t i = 0; i < h.size(); ++i) out[i] = half_to_float(h[i]);
  } else {
    throw Error("download of a " + std::string(dtype_name(dtype)) + " tensor as floats");
  }
  return out;
}

void DeviceTensor::poison() {
  VkDeviceSize b = (bytes() + 3) & ~VkDeviceSize(3);
  buffer->fill_u32(0x7fc00000u, offset, std::min(b, buffer->size() - offset));
}

DeviceTensor DeviceTensor::view(int64_t element_offset, std::vector<int64_t> new_shape) const {
  DeviceTensor v = *this;
  v.offset = offset + VkDeviceSize(element_offset) * dtype_size(dtype);
  v.shape = std::move(new_shape);
  if (v.offset + v.bytes() > buffer->size())
    throw Error("view " + v.shape_str() + " at element " + std::to_string(element_offset) + " overruns '" +
                buffer->label() + "'");
  return v;
}

}  // namespace r3
