// `regist3r devices`: the Vulkan devices and their capabilities.
#include <cstdio>
#include <map>

#include "runtime/context.h"
#include "runtime/ops/layer_norm.h"
#include "runtime/ops/linear.h"
#include "runtime/tuning.h"
#include "tools/command.h"
#include "tools/flag_set.h"

namespace {

struct DevicesSettings {};

int run_devices(const std::vector<std::string>& argv) {
  static const r3::tools::FlagSet<DevicesSettings> flags(
      "devices", "", "Lists the Vulkan devices (select one with --device INDEX|NAME or REGIST3R_DEVICE).", {});
  DevicesSettings s;
  if (flags.parse(argv, s).help) {
    std::printf("%s", flags.usage().c_str());
    return 0;
  }
  auto devices = r3::Context::list_devices();
  if (devices.empty()) {
    std::fprintf(stderr, "regist3r devices: no Vulkan devices found (install mesa-vulkan-drivers for lavapipe)\n");
    return 1;
  }
  for (auto& d : devices) {
    std::printf("%s", d.summary().c_str());
    // Kernel variants (issue #6): what Auto picks here, and what can run at all.
    namespace ops = r3::ops;
    auto runs = [](const std::string& why) { return why.empty() ? std::string("runs") : "not run (" + why + ")"; };
    std::printf("    kernel variants: linear auto = %s; smem %s; coopmat %s\n",
                ops::gemm_variant_name(ops::resolve_gemm_variant(d, {})),
                runs(ops::gemm_variant_unavailable(d, ops::GemmVariant::SharedMemory)).c_str(),
                runs(ops::gemm_variant_unavailable(d, ops::GemmVariant::CoopMatrix)).c_str());
    std::printf("                     layer_norm auto = %s; subgroup %s\n",
                ops::layer_norm_variant_name(ops::resolve_layer_norm_variant(d, ops::LayerNormVariant::Auto)),
                runs(ops::layer_norm_variant_unavailable(d, ops::LayerNormVariant::Subgroup)).c_str());
    // Kernel tuning (per device and driver version): where the table is and what it holds.
    const std::string path = r3::default_tuning_path();
    r3::TuningTable table;
    std::string state;
    try {
      table.open(path == "off" ? std::string() : path, r3::tuning_device_key(d));
      state = std::to_string(table.entries().size()) + " tuned shape classes";
    } catch (const std::exception& e) {
      state = std::string("unreadable: ") + e.what();
    }
    std::printf("    kernel tuning: %s (%s); `regist3r tune` measures, REGIST3R_TUNE=1 tunes on first use\n",
                path.c_str(), state.c_str());
    std::map<std::string, int> per_kernel;
    for (auto& [cls, e] : table.entries()) ++per_kernel[cls.substr(0, cls.find(' '))];
    for (auto& [kernel, n] : per_kernel) std::printf("                   %s: %d\n", kernel.c_str(), n);
  }
  return 0;
}

}  // namespace

R3_COMMAND("devices", "list the Vulkan devices and their capabilities", run_devices);
