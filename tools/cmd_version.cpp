#include <cstdio>

#include "tools/command.h"

R3_COMMAND("version", "print the version", [](const std::vector<std::string>&) {
  std::printf("regist3r-vk 0.1.0\n");
  return 0;
});
