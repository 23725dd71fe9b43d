// `regist3r devices`: the Vulkan devices and their capabilities.
#include <cstdio>

#include "runtime/context.h"
#include "tools/args.h"
#include "tools/command.h"

namespace {

int run_devices(const std::vector<std::string>& argv) {
  r3::tools::Args args(argv, {"help"}, {});
  if (args.flag("help")) {
    std::printf("usage: regist3r devices\n  Lists the Vulkan devices (select one with --device INDEX|NAME or REGIST3R_DEVICE).\n");
    return 0;
  }
  auto devices = r3::Context::list_devices();
  if (devices.empty()) {
    std::fprintf(stderr, "regist3r devices: no Vulkan devices found (install mesa-vulkan-drivers for lavapipe)\n");
    return 1;
  }
  for (auto& d : devices) std::printf("%s", d.summary().c_str());
  return 0;
}

}  // namespace

R3_COMMAND("devices", "list the Vulkan devices and their capabilities", run_devices);
