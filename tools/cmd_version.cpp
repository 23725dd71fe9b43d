#include <cstdio>

#include "tools/command.h"

// REGIST3R_VERSION: CMake's project version (tools/CMakeLists.txt), one source for both.
R3_COMMAND("version", "print the version", [](const std::vector<std::string>&) {
  std::printf("regist3r-vk %s\n", REGIST3R_VERSION);
  return 0;
});
