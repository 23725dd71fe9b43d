// regist3r: the command-line front end. Subcommands live in tools/cmd_*.cpp.
#include <algorithm>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "tools/command.h"

namespace r3::tools {
std::vector<CommandInfo>& commands() {
  static std::vector<CommandInfo> c;
  return c;
}
}  // namespace r3::tools

static void usage() {
  auto cmds = r3::tools::commands();
  std::sort(cmds.begin(), cmds.end(), [](auto& a, auto& b) { return a.name < b.name; });
  std::fprintf(stderr, "usage: regist3r COMMAND [ARGS...]\n\ncommands:\n");
  for (auto& c : cmds) std::fprintf(stderr, "  %-12s %s\n", c.name.c_str(), c.summary.c_str());
  std::fprintf(stderr, "\n`regist3r COMMAND --help` describes a command's options.\n");
}

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    usage();
    return argc < 2 ? 2 : 0;
  }
  const std::string name = argv[1];
  std::vector<std::string> args(argv + 2, argv + argc);
  for (auto& c : r3::tools::commands()) {
    if (c.name != name) continue;
    try {
      return c.run(args);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "regist3r %s: error: %s\n", name.c_str(), e.what());
      return 1;
    }
  }
  std::fprintf(stderr, "regist3r: unknown command '%s'\n\n", name.c_str());
  usage();
  return 2;
}
