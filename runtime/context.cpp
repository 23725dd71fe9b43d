#include "runtime/context.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include "core/format.h"
#include "runtime/buffer.h"
#include "runtime/kernel.h"
#include "runtime/vk_check.h"

namespace r3 {
namespace {

bool env_true(const char* name) {
  const char* v = std::getenv(name);
  return v && (std::string(v) == "1" || std::string(v) == "true" || std::string(v) == "on");
}

// REGIST3R_MEMORY_LIMIT_MIB=N: the device memory cap of set_memory_limit, in
// MiB, from the environment (to run as a smaller device would, and to reach
// the out-of-memory paths of whole commands); 0 bytes when unset.
VkDeviceSize memory_limit_from_env() {
  const char* v = std::getenv("REGIST3R_MEMORY_LIMIT_MIB");
  if (!v || !*v) return 0;
  char* end = nullptr;
  errno = 0;
  const unsigned long long mib = std::strtoull(v, &end, 10);
  if (errno || *end || mib == 0 || v[0] == '-' || mib > (1ull << 40))
    throw Error(std::string("REGIST3R_MEMORY_LIMIT_MIB='") + v + "' is not a positive number of MiB");
  return VkDeviceSize(mib) << 20;
}

std::string lower(std::string s) {
  for (auto& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool has_layer(const char* name) {
  uint32_t n = 0;
  vkEnumerateInstanceLayerProperties(&n, nullptr);
  std::vector<VkLayerProperties> layers(n);
  vkEnumerateInstanceLayerProperties(&n, layers.data());
  for (auto& l : layers)
    if (std::strcmp(l.layerName, name) == 0) return true;
  return false;
}

bool has_instance_extension(const char* name) {
  uint32_t n = 0;
  vkEnumerateInstanceExtensionProperties(nullptr, &n, nullptr);
  std::vector<VkExtensionProperties> ext(n);
  vkEnumerateInstanceExtensionProperties(nullptr, &n, ext.data());
  for (auto& e : ext)
    if (std::strcmp(e.extensionName, name) == 0) return true;
  return false;
}

std::vector<std::string> device_extensions(VkPhysicalDevice pd) {
  uint32_t n = 0;
  vkEnumerateDeviceExtensionProperties(pd, nullptr, &n, nullptr);
  std::vector<VkExtensionProperties> ext(n);
  vkEnumerateDeviceExtensionProperties(pd, nullptr, &n, ext.data());
  std::vector<std::string> out;
  for (auto& e : ext) out.push_back(e.extensionName);
  return out;
}

// REGIST3R_ICD=FILE.json: use that Vulkan driver only (another Mesa beside the
// stock one, for benchmarks and test runs under a second driver). The loader
// reads VK_DRIVER_FILES (and the older VK_ICD_FILENAMES) when it first loads.
void apply_icd_override() {
  const char* icd = std::getenv("REGIST3R_ICD");
  if (!icd || !*icd) return;
  if (!std::filesystem::is_regular_file(icd))
    throw Error(std::string("REGIST3R_ICD names ") + icd + ", which is not a file (a Vulkan ICD manifest, lvp_icd.json)");
  setenv("VK_DRIVER_FILES", icd, 1);
  setenv("VK_ICD_FILENAMES", icd, 1);
}

VkInstance create_instance(bool validation, bool* debug_utils) {
  apply_icd_override();
  uint32_t loader_version = VK_API_VERSION_1_0;
  vkEnumerateInstanceVersion(&loader_version);
  if (loader_version < VK_API_VERSION_1_1)
    throw Error("the Vulkan loader supports only API 1.0; regist3r needs Vulkan 1.1");
  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.pApplicationName = "regist3r";
  app.apiVersion = std::min<uint32_t>(loader_version, VK_API_VERSION_1_3);
  std::vector<const char*> layers, exts;
  *debug_utils = false;
  if (validation) {
    if (!has_layer("VK_LAYER_KHRONOS_validation"))
      throw Error("validation requested but VK_LAYER_KHRONOS_validation is not installed "
                  "(Debian package vulkan-validationlayers)");
    layers.push_back("VK_LAYER_KHRONOS_validation");
  }
  if (validation && has_instance_extension(VK_EXT_DEBUG_UTILS_EXTENSION_NAME)) {
    exts.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
    *debug_utils = true;
  }
  VkInstanceCreateFlags flags = 0;
  if (has_instance_extension(VK_KHR_PORTABILITY_ENUMERATION_EXTENSION_NAME)) {
    exts.push_back(VK_KHR_PORTABILITY_ENUMERATION_EXTENSION_NAME);
    flags |= VK_INSTANCE_CREATE_ENUMERATE_PORTABILITY_BIT_KHR;
  }
  VkInstanceCreateInfo ci{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  ci.flags = flags;
  ci.pApplicationInfo = &app;
  ci.enabledLayerCount = uint32_t(layers.size());
  ci.ppEnabledLayerNames = layers.data();
  ci.enabledExtensionCount = uint32_t(exts.size());
  ci.ppEnabledExtensionNames = exts.data();
  VkInstance inst = VK_NULL_HANDLE;
  VkResult r = vkCreateInstance(&ci, nullptr, &inst);
  if (r == VK_ERROR_INCOMPATIBLE_DRIVER)
    throw Error("no Vulkan driver found (install mesa-vulkan-drivers for lavapipe, or a GPU driver)");
  vk_check(r, "vkCreateInstance");
  return inst;
}

// VK_KHR_cooperative_matrix arrived in Vulkan headers 1.3.255; Debian 12 ships
// 1.3.239, so the one structure and entry point needed are declared here
// (values from the Vulkan registry).
#ifndef VK_KHR_cooperative_matrix
struct VkCooperativeMatrixPropertiesKHR {
  VkStructureType sType;
  void* pNext;
  uint32_t MSize, NSize, KSize;
  uint32_t AType, BType, CType, ResultType;  // VkComponentTypeKHR
  VkBool32 saturatingAccumulation;
  uint32_t scope;  // VkScopeKHR
};
typedef VkResult(VKAPI_PTR* PFN_vkGetPhysicalDeviceCooperativeMatrixPropertiesKHR)(
    VkPhysicalDevice, uint32_t*, VkCooperativeMatrixPropertiesKHR*);
constexpr VkStructureType kCooperativeMatrixPropertiesKHR = VkStructureType(1000506001);
#else
constexpr VkStructureType kCooperativeMatrixPropertiesKHR = VK_STRUCTURE_TYPE_COOPERATIVE_MATRIX_PROPERTIES_KHR;
#endif
constexpr uint32_t kComponentFloat16 = 0, kComponentFloat32 = 1, kScopeSubgroup = 3;

// The shapes of VK_KHR_cooperative_matrix (only called when the device has it).
// Only properties are queried, not the feature struct: validation layers older
// than the extension would flag its unknown sType in a pNext chain.
std::vector<CooperativeMatrixShape> cooperative_matrix_shapes(VkInstance inst, VkPhysicalDevice pd) {
  auto get = reinterpret_cast<PFN_vkGetPhysicalDeviceCooperativeMatrixPropertiesKHR>(
      vkGetInstanceProcAddr(inst, "vkGetPhysicalDeviceCooperativeMatrixPropertiesKHR"));
  std::vector<CooperativeMatrixShape> out;
  if (!get) return out;
  uint32_t n = 0;
  if (get(pd, &n, nullptr) != VK_SUCCESS || n == 0 || n > 4096) return out;
  std::vector<VkCooperativeMatrixPropertiesKHR> props(n);
  for (auto& p : props) {
    std::memset(&p, 0, sizeof p);
    p.sType = kCooperativeMatrixPropertiesKHR;
  }
  VkResult r = get(pd, &n, props.data());
  if (r != VK_SUCCESS && r != VK_INCOMPLETE) return out;
  for (uint32_t i = 0; i < n && i < props.size(); ++i) {
    const auto& p = props[i];
    out.push_back({p.MSize, p.NSize, p.KSize, uint32_t(p.AType), uint32_t(p.BType), uint32_t(p.CType),
                   uint32_t(p.ResultType), uint32_t(p.scope), p.saturatingAccumulation == VK_TRUE});
  }
  return out;
}

DeviceInfo query_device(VkInstance inst, VkPhysicalDevice pd, uint32_t index) {
  DeviceInfo d;
  d.index = index;
  VkPhysicalDeviceProperties props;
  vkGetPhysicalDeviceProperties(pd, &props);
  auto exts = device_extensions(pd);
  auto has_ext = [&](const char* n) { return std::find(exts.begin(), exts.end(), n) != exts.end(); };
  const bool v12 = props.apiVersion >= VK_API_VERSION_1_2;

  VkPhysicalDeviceProperties2 p2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
  VkPhysicalDeviceSubgroupProperties sg{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SUBGROUP_PROPERTIES};
  VkPhysicalDeviceDriverProperties drv{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
  VkPhysicalDeviceMaintenance3Properties m3{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MAINTENANCE_3_PROPERTIES};
  p2.pNext = &sg;
  sg.pNext = &m3;
  if (v12 || has_ext(VK_KHR_DRIVER_PROPERTIES_EXTENSION_NAME)) m3.pNext = &drv;
  vkGetPhysicalDeviceProperties2(pd, &p2);

  VkPhysicalDeviceFeatures2 f2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
  VkPhysicalDevice16BitStorageFeatures s16{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_16BIT_STORAGE_FEATURES};
  VkPhysicalDeviceShaderFloat16Int8Features f16{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SHADER_FLOAT16_INT8_FEATURES};
  f2.pNext = &s16;
  if (v12 || has_ext(VK_KHR_SHADER_FLOAT16_INT8_EXTENSION_NAME)) s16.pNext = &f16;
  vkGetPhysicalDeviceFeatures2(pd, &f2);

  d.name = props.deviceName;
  d.type = props.deviceType;
  d.api_version = props.apiVersion;
  d.driver_version = props.driverVersion;
  d.vendor_id = props.vendorID;
  d.device_id = props.deviceID;
  d.driver_id = drv.driverID;
  d.driver_name = drv.driverName;
  d.driver_info = drv.driverInfo;
  d.subgroup_size = sg.subgroupSize;
  d.subgroup_arithmetic = (sg.supportedOperations & VK_SUBGROUP_FEATURE_ARITHMETIC_BIT) &&
                          (sg.supportedStages & VK_SHADER_STAGE_COMPUTE_BIT);
  d.subgroup_shuffle = (sg.supportedOperations & VK_SUBGROUP_FEATURE_SHUFFLE_BIT) &&
                       (sg.supportedStages & VK_SHADER_STAGE_COMPUTE_BIT);
  const auto& L = props.limits;
  d.max_workgroup_invocations = L.maxComputeWorkGroupInvocations;
  for (int i = 0; i < 3; ++i) {
    d.max_workgroup_size[i] = L.maxComputeWorkGroupSize[i];
    d.max_workgroup_count[i] = L.maxComputeWorkGroupCount[i];
  }
  d.max_shared_memory = L.maxComputeSharedMemorySize;
  d.max_push_constants = L.maxPushConstantsSize;
  d.max_storage_buffer_range = L.maxStorageBufferRange;
  d.max_texel_buffer_elements = L.maxTexelBufferElements;
  d.min_storage_offset_alignment = L.minStorageBufferOffsetAlignment;
  d.min_texel_offset_alignment = L.minTexelBufferOffsetAlignment;
  d.max_allocation_size = m3.maxMemoryAllocationSize;
  d.shader_float16 = f16.shaderFloat16;
  d.storage_16bit = s16.storageBuffer16BitAccess;
  d.shader_int16 = f2.features.shaderInt16;
  d.cooperative_matrix = has_ext("VK_KHR_cooperative_matrix");
  d.f16_texel_buffers = true;
  for (VkFormat f : {VK_FORMAT_R16_SFLOAT, VK_FORMAT_R16G16B16A16_SFLOAT}) {
    VkFormatProperties fp{};
    vkGetPhysicalDeviceFormatProperties(pd, f, &fp);
    d.f16_texel_buffers = d.f16_texel_buffers && (fp.bufferFeatures & VK_FORMAT_FEATURE_UNIFORM_TEXEL_BUFFER_BIT);
  }
  if (d.cooperative_matrix) d.cooperative_matrix_shapes = cooperative_matrix_shapes(inst, pd);
  for (auto& c : d.cooperative_matrix_shapes)
    if (c.a_type == kComponentFloat16 && c.b_type == kComponentFloat16 && c.c_type == kComponentFloat32 &&
        c.result_type == kComponentFloat32 && c.scope == kScopeSubgroup)
      d.cooperative_matrix_f16_f32 = true;
  d.timestamp_period_ns = L.timestampPeriod;

  uint32_t nq = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(pd, &nq, nullptr);
  std::vector<VkQueueFamilyProperties> qf(nq);
  vkGetPhysicalDeviceQueueFamilyProperties(pd, &nq, qf.data());
  for (auto& q : qf)
    if ((q.queueFlags & VK_QUEUE_COMPUTE_BIT) && q.timestampValidBits > 0) d.timestamps = true;

  VkPhysicalDeviceMemoryProperties mp;
  vkGetPhysicalDeviceMemoryProperties(pd, &mp);
  for (uint32_t i = 0; i < mp.memoryHeapCount; ++i)
    d.heaps.push_back({mp.memoryHeaps[i].size, (mp.memoryHeaps[i].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT) != 0});
  for (uint32_t i = 0; i < mp.memoryTypeCount; ++i) {
    auto f = mp.memoryTypes[i].propertyFlags;
    if ((f & VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT) && (f & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT) &&
        (f & VK_MEMORY_PROPERTY_HOST_COHERENT_BIT) && d.type != VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU)
      d.unified_memory = true;
  }
  return d;
}

int type_rank(VkPhysicalDeviceType t) {
  switch (t) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU: return 0;
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU: return 1;
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU: return 2;
    case VK_PHYSICAL_DEVICE_TYPE_CPU: return 3;
    default: return 4;
  }
}

std::vector<VkPhysicalDevice> physical_devices(VkInstance inst) {
  uint32_t n = 0;
  R3_VK(vkEnumeratePhysicalDevices(inst, &n, nullptr));
  std::vector<VkPhysicalDevice> pds(n);
  R3_VK(vkEnumeratePhysicalDevices(inst, &n, pds.data()));
  return pds;
}

}  // namespace

std::string CooperativeMatrixShape::str() const {
  auto type = [](uint32_t t) -> std::string {
    static const char* names[] = {"f16", "f32", "f64", "s8", "s16", "s32", "s64", "u8", "u16", "u32", "u64"};
    return t < std::size(names) ? names[t] : "type" + std::to_string(t);
  };
  std::string sc = scope == 3 ? "subgroup" : scope == 2 ? "workgroup" : scope == 1 ? "device" : "scope" + std::to_string(scope);
  return std::to_string(m) + "x" + std::to_string(n) + "x" + std::to_string(k) + " " + type(a_type) + "*" +
         type(b_type) + "+" + type(c_type) + "->" + type(result_type) + " " + sc + (saturating ? " saturating" : "");
}

std::string DeviceInfo::type_name() const {
  switch (type) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU: return "discrete GPU";
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU: return "integrated GPU";
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU: return "virtual GPU";
    case VK_PHYSICAL_DEVICE_TYPE_CPU: return "CPU";
    default: return "other";
  }
}

std::string DeviceInfo::api_version_str() const {
  return std::to_string(VK_API_VERSION_MAJOR(api_version)) + "." + std::to_string(VK_API_VERSION_MINOR(api_version)) +
         "." + std::to_string(VK_API_VERSION_PATCH(api_version));
}

std::string DeviceInfo::summary() const {
  std::ostringstream os;
  os << "[" << index << "] " << name << " (" << type_name() << ")\n"
     << "    driver: " << (driver_name.empty() ? "?" : driver_name) << " " << driver_info << ", Vulkan "
     << api_version_str() << "\n"
     << "    subgroup size " << subgroup_size << (subgroup_arithmetic ? ", arithmetic" : "")
     << (subgroup_shuffle ? ", shuffle" : "") << "; max workgroup " << max_workgroup_invocations << " invocations ("
     << max_workgroup_size[0] << "x" << max_workgroup_size[1] << "x" << max_workgroup_size[2] << "); shared memory "
     << format_bytes(max_shared_memory) << "\n"
     << "    fp16 arithmetic " << (shader_float16 ? "yes" : "no") << ", 16-bit storage "
     << (storage_16bit ? "yes" : "no") << ", f16 texel buffers " << (f16_texel_buffers ? "yes" : "no")
     << ", cooperative matrix " << (cooperative_matrix ? "yes" : "no")
     << ", timestamps " << (timestamps ? "yes" : "no") << "\n"
     << "    max storage binding " << format_bytes(max_storage_buffer_range) << ", max texel buffer "
     << max_texel_buffer_elements << " texels, max allocation " << format_bytes(max_allocation_size)
     << ", push constants " << max_push_constants << " B\n"
     << "    memory heaps:";
  for (size_t i = 0; i < heaps.size(); ++i)
    os << (i ? "," : "") << " " << format_bytes(heaps[i].size) << (heaps[i].device_local ? " device-local" : "");
  os << (unified_memory ? " (unified: host-visible device memory)" : "") << "\n";
  if (cooperative_matrix) {
    os << "    cooperative matrix shapes (VK_KHR_cooperative_matrix):";
    if (cooperative_matrix_shapes.empty()) os << " none reported";
    for (size_t i = 0; i < cooperative_matrix_shapes.size(); ++i)
      os << (i ? "," : "") << " " << cooperative_matrix_shapes[i].str();
    os << "\n";
  }
  return os.str();
}

std::vector<DeviceInfo> Context::list_devices() {
  bool debug_utils = false;
  VkInstance inst = create_instance(false, &debug_utils);
  std::vector<DeviceInfo> out;
  try {
    auto pds = physical_devices(inst);
    for (uint32_t i = 0; i < pds.size(); ++i) out.push_back(query_device(inst, pds[i], i));
  } catch (...) {
    vkDestroyInstance(inst, nullptr);
    throw;
  }
  vkDestroyInstance(inst, nullptr);
  return out;
}

Context::Context(const ContextOptions& options) {
  memory_limit_ = memory_limit_from_env();
  const char* validation_env = std::getenv("REGIST3R_VALIDATION");
  validation_fatal_ = options.validation_fatal || (validation_env && std::string(validation_env) == "fatal");
  const bool validation = options.validation || validation_fatal_ || env_true("REGIST3R_VALIDATION");
  bool debug_utils = false;
  instance_ = create_instance(validation, &debug_utils);
  try {
    if (debug_utils) {
      auto create = reinterpret_cast<PFN_vkCreateDebugUtilsMessengerEXT>(
          vkGetInstanceProcAddr(instance_, "vkCreateDebugUtilsMessengerEXT"));
      VkDebugUtilsMessengerCreateInfoEXT mi{VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
      mi.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
      mi.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                       VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT;
      mi.pfnUserCallback = &Context::debug_callback;
      mi.pUserData = this;
      R3_VK(create(instance_, &mi, nullptr, &messenger_));
    }

    auto pds = physical_devices(instance_);
    if (pds.empty()) throw Error("no Vulkan devices found");
    std::vector<DeviceInfo> infos;
    for (uint32_t i = 0; i < pds.size(); ++i) infos.push_back(query_device(instance_, pds[i], i));

    std::string want = options.device;
    if (want.empty())
      if (const char* env = std::getenv("REGIST3R_DEVICE")) want = env;
    int chosen = -1;
    if (!want.empty()) {
      bool numeric = std::all_of(want.begin(), want.end(), [](char c) { return std::isdigit((unsigned char)c); });
      if (numeric) {
        unsigned long idx = std::stoul(want);
        if (idx >= infos.size())
          throw Error("device index " + want + " out of range: " + std::to_string(infos.size()) + " device(s)");
        chosen = int(idx);
      } else {
        for (auto& d : infos)
          if (lower(d.name).find(lower(want)) != std::string::npos) { chosen = int(d.index); break; }
        if (chosen < 0) {
          std::string names;
          for (auto& d : infos) names += (names.empty() ? "" : ", ") + d.name;
          throw Error("no Vulkan device matches '" + want + "' (devices: " + names + ")");
        }
      }
    } else {
      chosen = 0;
      for (auto& d : infos)
        if (type_rank(d.type) < type_rank(infos[size_t(chosen)].type)) chosen = int(d.index);
    }
    physical_ = pds[size_t(chosen)];
    info_ = infos[size_t(chosen)];
    if (info_.api_version < VK_API_VERSION_1_1)
      throw Error("device " + info_.name + " supports only Vulkan " + info_.api_version_str() + "; 1.1 is needed");

    uint32_t nq = 0;
    vkGetPhysicalDeviceQueueFamilyProperties(physical_, &nq, nullptr);
    std::vector<VkQueueFamilyProperties> qf(nq);
    vkGetPhysicalDeviceQueueFamilyProperties(physical_, &nq, qf.data());
    int family = -1;
    for (uint32_t i = 0; i < nq; ++i)  // prefer a compute queue with timestamps
      if ((qf[i].queueFlags & VK_QUEUE_COMPUTE_BIT) && (family < 0 || qf[i].timestampValidBits > 0)) {
        if (family < 0 || qf[size_t(family)].timestampValidBits == 0) family = int(i);
      }
    if (family < 0) throw Error("device " + info_.name + " has no compute queue");
    queue_family_ = uint32_t(family);
    info_.timestamps = qf[queue_family_].timestampValidBits > 0;

    float prio = 1.0f;
    VkDeviceQueueCreateInfo qi{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
    qi.queueFamilyIndex = queue_family_;
    qi.queueCount = 1;
    qi.pQueuePriorities = &prio;
    VkPhysicalDeviceFeatures2 f2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
    VkPhysicalDevice16BitStorageFeatures s16{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_16BIT_STORAGE_FEATURES};
    VkPhysicalDeviceShaderFloat16Int8Features f16{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SHADER_FLOAT16_INT8_FEATURES};
    f2.features.shaderInt16 = info_.shader_int16;
    f2.pNext = &s16;
    s16.storageBuffer16BitAccess = info_.storage_16bit;
    std::vector<const char*> dev_exts;
    auto exts = device_extensions(physical_);
    auto has_ext = [&](const char* n) { return std::find(exts.begin(), exts.end(), n) != exts.end(); };
    if (info_.shader_float16) {
      s16.pNext = &f16;
      f16.shaderFloat16 = VK_TRUE;
      if (info_.api_version < VK_API_VERSION_1_2) dev_exts.push_back(VK_KHR_SHADER_FLOAT16_INT8_EXTENSION_NAME);
    }
    if (has_ext("VK_KHR_portability_subset")) dev_exts.push_back("VK_KHR_portability_subset");
    VkDeviceCreateInfo di{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
    di.pNext = &f2;
    di.queueCreateInfoCount = 1;
    di.pQueueCreateInfos = &qi;
    di.enabledExtensionCount = uint32_t(dev_exts.size());
    di.ppEnabledExtensionNames = dev_exts.data();
    R3_VK(vkCreateDevice(physical_, &di, nullptr, &device_));
    vkGetDeviceQueue(device_, queue_family_, 0, &queue_);

    VkPhysicalDeviceMemoryProperties mp;
    vkGetPhysicalDeviceMemoryProperties(physical_, &mp);
    int dev_type = -1, unified_type = -1, staging = -1;
    for (uint32_t i = 0; i < mp.memoryTypeCount; ++i) {
      auto f = mp.memoryTypes[i].propertyFlags;
      bool dl = f & VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT;
      bool hv = (f & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT) && (f & VK_MEMORY_PROPERTY_HOST_COHERENT_BIT);
      if (dl && dev_type < 0) dev_type = int(i);
      if (dl && hv && unified_type < 0) unified_type = int(i);
      if (hv && staging < 0) staging = int(i);
    }
    if (staging < 0) throw Error("device " + info_.name + " has no host-visible coherent memory");
    if (info_.unified_memory && unified_type >= 0) {
      device_memory_type_ = uint32_t(unified_type);
      device_memory_host_visible_ = true;
    } else if (dev_type >= 0) {
      device_memory_type_ = uint32_t(dev_type);
      device_memory_host_visible_ = (mp.memoryTypes[dev_type].propertyFlags & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT) &&
                                    (mp.memoryTypes[dev_type].propertyFlags & VK_MEMORY_PROPERTY_HOST_COHERENT_BIT);
    } else {
      device_memory_type_ = uint32_t(staging);
      device_memory_host_visible_ = true;
    }
    staging_memory_type_ = uint32_t(staging);

    VkCommandPoolCreateInfo pi{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
    pi.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT | VK_COMMAND_POOL_CREATE_TRANSIENT_BIT;
    pi.queueFamilyIndex = queue_family_;
    R3_VK(vkCreateCommandPool(device_, &pi, nullptr, &one_shot_pool_));

    std::string cache = options.pipeline_cache_path;
    if (cache.empty())
      if (const char* env = std::getenv("REGIST3R_PIPELINE_CACHE")) cache = env;
    if (cache.empty() && !cache_dir().empty()) cache = cache_dir() + "/pipeline_cache.bin";
    if (cache != "off") pipeline_cache_file_ = cache;
    load_pipeline_cache();

    const std::string tuning = options.tuning_path.empty() ? default_tuning_path() : options.tuning_path;
    tuning_.open(tuning == "off" ? std::string() : tuning, tuning_device_key(info_));
    if (options.tune_on_first_use || env_true("REGIST3R_TUNE")) tuning_.mode = TuneMode::OnFirstUse;
    kernels_ = std::make_unique<KernelCache>(*this);
  } catch (...) {
    release();
    throw;
  }
}

Context::~Context() { release(); }

std::string cache_dir() {
  std::filesystem::path base;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) base = x;
  else if (const char* h = std::getenv("HOME"); h && *h) base = std::filesystem::path(h) / ".cache";
  return base.empty() ? std::string() : (base / "regist3r").string();
}

std::string default_tuning_path() {
  if (const char* env = std::getenv("REGIST3R_TUNING"); env && *env) return env;
  return cache_dir().empty() ? std::string("off") : cache_dir() + "/tuning.json";
}

std::string tuning_device_key(const DeviceInfo& info) {
  return info.name + " | " + info.driver_name + " " + info.driver_info;
}

void Context::release() {
  if (device_) vkDeviceWaitIdle(device_);
  try {
    tuning_.save();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "warning: %s\n", e.what());
  }
  dummy_.reset();
  kernels_.reset();
  if (pipeline_cache_) {
    save_pipeline_cache();
    vkDestroyPipelineCache(device_, pipeline_cache_, nullptr);
    pipeline_cache_ = VK_NULL_HANDLE;
  }
  if (one_shot_pool_) vkDestroyCommandPool(device_, one_shot_pool_, nullptr);
  one_shot_pool_ = VK_NULL_HANDLE;
  if (device_) vkDestroyDevice(device_, nullptr);
  device_ = VK_NULL_HANDLE;
  if (messenger_) {
    auto destroy = reinterpret_cast<PFN_vkDestroyDebugUtilsMessengerEXT>(
        vkGetInstanceProcAddr(instance_, "vkDestroyDebugUtilsMessengerEXT"));
    if (destroy) destroy(instance_, messenger_, nullptr);
    messenger_ = VK_NULL_HANDLE;
  }
  if (instance_) vkDestroyInstance(instance_, nullptr);
  instance_ = VK_NULL_HANDLE;
}

VKAPI_ATTR VkBool32 VKAPI_CALL Context::debug_callback(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                       VkDebugUtilsMessageTypeFlagsEXT,
                                                       const VkDebugUtilsMessengerCallbackDataEXT* data, void* user) {
  auto* self = static_cast<Context*>(user);
  std::string msg = std::string(severity >= VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT ? "error: " : "warning: ") +
                    (data && data->pMessage ? data->pMessage : "");
  {
    std::lock_guard<std::mutex> lock(self->messages_mutex_);
    self->messages_.push_back(msg);
  }
  std::fprintf(stderr, "[vulkan validation] %s\n", msg.c_str());
  if (self->validation_fatal_) {
    std::fprintf(stderr, "regist3r: ending on a Vulkan validation message (REGIST3R_VALIDATION=fatal)\n");
    std::fflush(stderr);
    std::_Exit(kValidationExitCode);
  }
  return VK_FALSE;
}

size_t Context::validation_message_count() const {
  std::lock_guard<std::mutex> lock(messages_mutex_);
  return messages_.size();
}

std::vector<std::string> Context::validation_messages() const {
  std::lock_guard<std::mutex> lock(messages_mutex_);
  return messages_;
}

void Context::note_alloc(VkDeviceSize bytes) {
  VkDeviceSize now = allocated_ += bytes;
  VkDeviceSize peak = peak_.load();
  while (now > peak && !peak_.compare_exchange_weak(peak, now)) {}
}

void Context::note_free(VkDeviceSize bytes) { allocated_ -= bytes; }

VkDeviceSize Context::heap_budget() const {
  VkPhysicalDeviceMemoryProperties mp;
  vkGetPhysicalDeviceMemoryProperties(physical_, &mp);
  const VkDeviceSize heap = mp.memoryHeaps[mp.memoryTypes[device_memory_type_].heapIndex].size;
  return memory_limit_ ? std::min(heap, memory_limit_) : heap;
}

const std::shared_ptr<Buffer>& Context::dummy_buffer() {
  if (!dummy_) {
    dummy_ = Buffer::create(*this, 256, "dummy");
    dummy_->fill_u32(0);
  }
  return dummy_;
}

void Context::run_one_shot(const std::function<void(VkCommandBuffer)>& record) {
  VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
  ai.commandPool = one_shot_pool_;
  ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  ai.commandBufferCount = 1;
  VkCommandBuffer cb;
  R3_VK(vkAllocateCommandBuffers(device_, &ai, &cb));
  VkFence fence = VK_NULL_HANDLE;
  try {
    VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
    bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
    R3_VK(vkBeginCommandBuffer(cb, &bi));
    record(cb);
    R3_VK(vkEndCommandBuffer(cb));
    VkFenceCreateInfo fi{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    R3_VK(vkCreateFence(device_, &fi, nullptr, &fence));
    submit_and_wait(cb, fence);
  } catch (...) {
    if (fence) vkDestroyFence(device_, fence, nullptr);
    vkFreeCommandBuffers(device_, one_shot_pool_, 1, &cb);
    throw;
  }
  vkDestroyFence(device_, fence, nullptr);
  vkFreeCommandBuffers(device_, one_shot_pool_, 1, &cb);
}

void Context::submit_and_wait(VkCommandBuffer cb, VkFence fence) {
  R3_VK(vkResetFences(device_, 1, &fence));
  VkSubmitInfo si{VK_STRUCTURE_TYPE_SUBMIT_INFO};
  si.commandBufferCount = 1;
  si.pCommandBuffers = &cb;
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    R3_VK(vkQueueSubmit(queue_, 1, &si, fence));
  }
  R3_VK(vkWaitForFences(device_, 1, &fence, VK_TRUE, UINT64_MAX));
}

void Context::load_pipeline_cache() {
  std::vector<char> data;
  if (!pipeline_cache_file_.empty()) {
    std::ifstream in(pipeline_cache_file_, std::ios::binary);
    if (in) data.assign(std::istreambuf_iterator<char>(in), {});
    // Only hand the driver a cache written for this exact device (header: length,
    // version, vendor, device, UUID), so a stale or foreign file is simply ignored.
    VkPhysicalDeviceProperties props;
    vkGetPhysicalDeviceProperties(physical_, &props);
    bool ok = data.size() >= 32;
    if (ok) {
      uint32_t hdr[4];
      std::memcpy(hdr, data.data(), 16);
      ok = hdr[0] >= 32 && hdr[1] == VK_PIPELINE_CACHE_HEADER_VERSION_ONE && hdr[2] == props.vendorID &&
           hdr[3] == props.deviceID && std::memcmp(data.data() + 16, props.pipelineCacheUUID, VK_UUID_SIZE) == 0;
    }
    if (!ok) data.clear();
  }
  VkPipelineCacheCreateInfo ci{VK_STRUCTURE_TYPE_PIPELINE_CACHE_CREATE_INFO};
  ci.initialDataSize = data.size();
  ci.pInitialData = data.empty() ? nullptr : data.data();
  pipeline_cache_loaded_bytes_ = data.size();
  if (vkCreatePipelineCache(device_, &ci, nullptr, &pipeline_cache_) != VK_SUCCESS) {
    ci.initialDataSize = 0;
    ci.pInitialData = nullptr;
    pipeline_cache_loaded_bytes_ = 0;
    R3_VK(vkCreatePipelineCache(device_, &ci, nullptr, &pipeline_cache_));
  }
}

void Context::save_pipeline_cache() {
  if (pipeline_cache_file_.empty()) return;
  size_t size = 0;
  if (vkGetPipelineCacheData(device_, pipeline_cache_, &size, nullptr) != VK_SUCCESS || size == 0) return;
  std::vector<char> data(size);
  if (vkGetPipelineCacheData(device_, pipeline_cache_, &size, data.data()) != VK_SUCCESS) return;
  std::error_code ec;
  std::filesystem::path p(pipeline_cache_file_);
  std::filesystem::create_directories(p.parent_path(), ec);
  // Write-then-rename: concurrent processes never see a torn file. Failure is not an error.
  std::string tmp = pipeline_cache_file_ + ".tmp" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return;
    out.write(data.data(), std::streamsize(size));
    if (!out) { std::filesystem::remove(tmp, ec); return; }
  }
  std::filesystem::rename(tmp, p, ec);
  if (ec) std::filesystem::remove(tmp, ec);
}

const char* vk_result_name(VkResult r) {
  switch (r) {
#define R3_CASE(x) case x: return #x;
    R3_CASE(VK_SUCCESS) R3_CASE(VK_NOT_READY) R3_CASE(VK_TIMEOUT) R3_CASE(VK_INCOMPLETE)
    R3_CASE(VK_ERROR_OUT_OF_HOST_MEMORY) R3_CASE(VK_ERROR_OUT_OF_DEVICE_MEMORY)
    R3_CASE(VK_ERROR_INITIALIZATION_FAILED) R3_CASE(VK_ERROR_DEVICE_LOST) R3_CASE(VK_ERROR_MEMORY_MAP_FAILED)
    R3_CASE(VK_ERROR_LAYER_NOT_PRESENT) R3_CASE(VK_ERROR_EXTENSION_NOT_PRESENT) R3_CASE(VK_ERROR_FEATURE_NOT_PRESENT)
    R3_CASE(VK_ERROR_INCOMPATIBLE_DRIVER) R3_CASE(VK_ERROR_TOO_MANY_OBJECTS) R3_CASE(VK_ERROR_FORMAT_NOT_SUPPORTED)
    R3_CASE(VK_ERROR_FRAGMENTED_POOL) R3_CASE(VK_ERROR_OUT_OF_POOL_MEMORY) R3_CASE(VK_ERROR_INVALID_SHADER_NV)
#undef R3_CASE
    default: return "VkResult(unknown)";
  }
}

}  // namespace r3
