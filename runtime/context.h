#pragma once
// Vulkan instance + logical device for compute: device selection (index or name
// substring, CPU devices allowed), capability report, the validation layer with
// a message counter, the pipeline cache, memory accounting.
#include <vulkan/vulkan.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "runtime/tuning.h"

namespace r3 {

struct MemoryHeapInfo {
  VkDeviceSize size = 0;
  bool device_local = false;
};

// One matrix shape a VK_KHR_cooperative_matrix device supports (from
// vkGetPhysicalDeviceCooperativeMatrixPropertiesKHR). Component types use
// VkComponentTypeKHR values (0 float16, 1 float32, ...), scope VkScopeKHR (3 subgroup).
struct CooperativeMatrixShape {
  uint32_t m = 0, n = 0, k = 0;
  uint32_t a_type = 0, b_type = 0, c_type = 0, result_type = 0;
  uint32_t scope = 0;
  bool saturating = false;
  std::string str() const;  // e.g. "16x16x16 f16*f16+f32->f32 subgroup"
};

struct DeviceInfo {
  uint32_t index = 0;
  std::string name;
  VkPhysicalDeviceType type = VK_PHYSICAL_DEVICE_TYPE_OTHER;
  std::string driver_name, driver_info;
  VkDriverId driver_id = VkDriverId(0);
  uint32_t api_version = 0, driver_version = 0, vendor_id = 0, device_id = 0;
  uint32_t subgroup_size = 0;
  bool subgroup_arithmetic = false, subgroup_shuffle = false;
  uint32_t max_workgroup_invocations = 0;
  uint32_t max_workgroup_size[3] = {0, 0, 0};
  uint32_t max_workgroup_count[3] = {0, 0, 0};
  uint32_t max_shared_memory = 0;
  uint32_t max_push_constants = 0;
  VkDeviceSize max_storage_buffer_range = 0;
  uint32_t max_texel_buffer_elements = 0;
  VkDeviceSize min_storage_offset_alignment = 0, min_texel_offset_alignment = 0;
  VkDeviceSize max_allocation_size = 0;
  bool shader_float16 = false, storage_16bit = false, shader_int16 = false;
  bool cooperative_matrix = false;  // VK_KHR_cooperative_matrix
  // R16F and RGBA16F uniform texel buffers: how float16 weights are read.
  bool f16_texel_buffers = false;
  std::vector<CooperativeMatrixShape> cooperative_matrix_shapes;
  bool cooperative_matrix_f16_f32 = false;  // a subgroup shape with fp16 A, B and fp32 C, result
  bool timestamps = false;
  float timestamp_period_ns = 0;
  std::vector<MemoryHeapInfo> heaps;
  bool unified_memory = false;  // a host-visible device-local memory type exists

  bool is_cpu() const { return type == VK_PHYSICAL_DEVICE_TYPE_CPU; }
  bool is_llvmpipe() const { return driver_id == VK_DRIVER_ID_MESA_LLVMPIPE; }
  std::string type_name() const;
  std::string api_version_str() const;
  std::string summary() const;  // multi-line capability report
};

// The exit code of a process ended by a validation message under
// ContextOptions::validation_fatal.
inline constexpr int kValidationExitCode = 70;

struct ContextOptions {
  // Device index ("0") or case-insensitive name substring ("llvmpipe"); empty:
  // $REGIST3R_DEVICE, else the first discrete GPU, then integrated, virtual, CPU.
  std::string device;
  // Khronos validation layer (also enabled by REGIST3R_VALIDATION=1).
  bool validation = false;
  // Validation on, and any message ends the process at once with the message
  // on stderr and exit code kValidationExitCode (REGIST3R_VALIDATION=fatal):
  // for test runs of the command line, where a message would otherwise only
  // be printed.
  bool validation_fatal = false;
  // On-disk VkPipelineCache; empty: $REGIST3R_PIPELINE_CACHE, else
  // $XDG_CACHE_HOME/regist3r (or ~/.cache/regist3r); "off" disables it.
  std::string pipeline_cache_path;
  // Kernel tuning table (runtime/tuning.h); empty: $REGIST3R_TUNING, else
  // tuning.json beside the pipeline cache; "off": in memory only.
  std::string tuning_path;
  // Measure shape classes missing from the table the first time they are
  // recorded (also REGIST3R_TUNE=1).
  bool tune_on_first_use = false;
};

class KernelCache;
class Buffer;

// $XDG_CACHE_HOME/regist3r (or ~/.cache/regist3r; empty without either):
// the pipeline cache and the tuning table live there.
std::string cache_dir();
// $REGIST3R_TUNING, else tuning.json in cache_dir() ("off" when there is none).
std::string default_tuning_path();
// Tuning table key of a device and driver version: "<device name> | <driver name> <driver info>".
std::string tuning_device_key(const DeviceInfo& info);

class Context {
 public:
  static std::vector<DeviceInfo> list_devices();
  explicit Context(const ContextOptions& options = {});
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  const DeviceInfo& info() const { return info_; }
  VkInstance instance() const { return instance_; }
  VkPhysicalDevice physical_device() const { return physical_; }
  VkDevice device() const { return device_; }
  VkQueue queue() const { return queue_; }
  uint32_t queue_family() const { return queue_family_; }
  VkPipelineCache pipeline_cache() const { return pipeline_cache_; }
  KernelCache& kernels() { return *kernels_; }
  // The tuned kernel configurations of this device and driver (saved at destruction).
  TuningTable& tuning() { return tuning_; }
  const TuningTable& tuning() const { return tuning_; }

  // Memory type for new buffers: device-local (and host-visible where unified).
  uint32_t device_memory_type() const { return device_memory_type_; }
  bool device_memory_host_visible() const { return device_memory_host_visible_; }
  uint32_t staging_memory_type() const { return staging_memory_type_; }

  // Device memory accounting (bytes currently allocated by this context, and the peak).
  void note_alloc(VkDeviceSize bytes);
  void note_free(VkDeviceSize bytes);
  VkDeviceSize allocated_bytes() const { return allocated_; }
  // Bytes of the on-disk pipeline cache handed to the driver at start (0: none,
  // or a file written for another device or driver, which is ignored).
  size_t pipeline_cache_loaded_bytes() const { return pipeline_cache_loaded_bytes_; }
  VkDeviceSize peak_allocated_bytes() const { return peak_; }
  void reset_peak() { peak_ = allocated_.load(); }
  VkDeviceSize heap_budget() const;  // size of the heap new buffers come from (or the limit below)
  // Caps the device memory this context may allocate (0: the heap size): to
  // run as a smaller device would, and to test out-of-memory paths. Starts at
  // $REGIST3R_MEMORY_LIMIT_MIB MiB when that is set.
  void set_memory_limit(VkDeviceSize bytes) { memory_limit_ = bytes; }

  // Validation messages (warnings and errors) seen since creation.
  size_t validation_message_count() const;
  std::vector<std::string> validation_messages() const;
  bool validation_enabled() const { return messenger_ != VK_NULL_HANDLE; }

  // A small zero-filled buffer bound where a kernel's optional input is absent.
  const std::shared_ptr<Buffer>& dummy_buffer();

  // Runs `record` in a one-off command buffer and waits for it (uploads/copies).
  void run_one_shot(const std::function<void(VkCommandBuffer)>& record);

  // Submits one recorded command buffer and waits on `fence` (reset first):
  // the one way work reaches the queue, for CommandStream and run_one_shot.
  // Queue access is serialised here, as Vulkan requires of a shared queue.
  void submit_and_wait(VkCommandBuffer cb, VkFence fence);

 private:
  VkDeviceSize memory_limit_ = 0;
  static VKAPI_ATTR VkBool32 VKAPI_CALL debug_callback(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                       VkDebugUtilsMessageTypeFlagsEXT types,
                                                       const VkDebugUtilsMessengerCallbackDataEXT* data, void* user);
  void release();  // destroys every Vulkan object (destructor, and a constructor that throws)
  void load_pipeline_cache();
  void save_pipeline_cache();

  VkInstance instance_ = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger_ = VK_NULL_HANDLE;
  bool validation_fatal_ = false;
  VkPhysicalDevice physical_ = VK_NULL_HANDLE;
  VkDevice device_ = VK_NULL_HANDLE;
  VkQueue queue_ = VK_NULL_HANDLE;
  uint32_t queue_family_ = 0;
  VkCommandPool one_shot_pool_ = VK_NULL_HANDLE;
  VkPipelineCache pipeline_cache_ = VK_NULL_HANDLE;
  std::string pipeline_cache_file_;
  size_t pipeline_cache_loaded_bytes_ = 0;
  DeviceInfo info_;
  uint32_t device_memory_type_ = 0, staging_memory_type_ = 0;
  bool device_memory_host_visible_ = false;
  std::atomic<VkDeviceSize> allocated_{0}, peak_{0};
  std::mutex queue_mutex_;
  mutable std::mutex messages_mutex_;

  std::vector<std::string> messages_;
  std::unique_ptr<KernelCache> kernels_;
  std::shared_ptr<Buffer> dummy_;
  TuningTable tuning_;
};

}  // namespace r3
