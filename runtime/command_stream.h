#pragma once
// Records many dispatches and submits them as one command buffer. Recording is
// deferred: dispatches are collected, then `submit_and_wait` builds descriptor
// sets, inserts a compute-to-compute barrier only where a dispatch touches a
// buffer range written earlier in the batch (or writes one read earlier), and
// optionally writes a timestamp after every dispatch for profiling.
#include <vulkan/vulkan.h>

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "runtime/buffer.h"
#include "runtime/kernel.h"

namespace r3 {

class Context;

struct Binding {
  std::shared_ptr<Buffer> buffer;  // kept alive until the batch completes
  VkDeviceSize offset = 0;
  VkDeviceSize range = 0;
  VkFormat texel_format = VK_FORMAT_R32G32B32A32_SFLOAT;  // texel-buffer bindings only
};

// Binds a whole tensor; texel-buffer bindings view it as `texel_format` texels.
Binding bind(const DeviceTensor& t, VkFormat texel_format = VK_FORMAT_R32G32B32A32_SFLOAT);

struct DispatchTiming {
  std::string label;  // kernel name, or the label given to dispatch()
  double ms = 0;
};

class CommandStream {
 public:
  // profile: a timestamp after every dispatch; each submit's timings are also
  // appended to `profile_sink` when given (a profile over many submits).
  explicit CommandStream(Context& ctx, bool profile = false, std::vector<DispatchTiming>* profile_sink = nullptr);
  ~CommandStream();
  CommandStream(const CommandStream&) = delete;
  CommandStream& operator=(const CommandStream&) = delete;

  // Checks the bindings against the kernel's declared interface and the device
  // limits (throws r3::Error naming kernel and binding), then queues the dispatch.
  void dispatch(const Kernel& kernel, std::vector<Binding> bindings, const void* push, uint32_t push_bytes,
                std::array<uint32_t, 3> groups, std::string label = {});
  template <PushConstantBlock Push>
  void dispatch(
const Kernel& kernel, std::vector<Binding> bindings, const Push& push,
                std::array<uint32_t, 3> groups, std::string label = {}) {
    dispatch(kernel, std::move(bindings), &push, uint32_t(sizeof(Push)), groups, std::move(label));
  }
  // Buffer-to-buffer copy of a whole tensor (same byte size).
  void copy(const DeviceTensor& src, const DeviceTensor& dst);

  // Executes everything queued and waits; the stream is empty and reusable after.
  void submit_and_wait();
  size_t pending() const { return ops_.size(); }
  // The context the stream records for: ops take the stream alone and reach
  // kernels, limits and scratch memory through it.
  Context& context() const { return ctx_; }


  bool profiling() const { return profile_; }
  // Of the last submit: per-dispatch GPU times (profiling only), barrier count, wall time.
  const std::vector<DispatchTiming>& timings() const { return timings_; }
  size_t last_barrier_count() const { return last_barriers_; }
  double last_submit_ms() const { return last_submit_ms_; }
  // The last submit's time on the device: the sum of its dispatch times when
  // profiling, else its submit-to-fence wall time. What benchmarks and the tuner compare.
  double last_submit_gpu_ms() const {
    if (!profile_) return last_submit_ms_;
    double ms = 0;
    for (auto& d : timings_) ms += d.ms;
    return ms;
  }

 private:
  struct Op {
    const Kernel* kernel = nullptr;  // null: copy
    std::vector<Binding> bindings;   // copy: [src, dst]
    std::vector<uint8_t> push;
    std::array<uint32_t, 3> groups{};
    std::string label;
  };
  Context& ctx_;
  bool profile_;
  VkCommandPool pool_ = VK_NULL_HANDLE;
  VkCommandBuffer cb_ = VK_NULL_HANDLE;
  VkFence fence_ = VK_NULL_HANDLE;
  std::vector<Op> ops_;
  std::vector<DispatchTiming> timings_;
  std::vector<DispatchTiming>* profile_sink_ = nullptr;
  size_t last_barriers_ = 0;
  double last_submit_ms_ = 0;
};

}  // namespace r3
