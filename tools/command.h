#pragma once
// Subcommand registry of the `regist3r` executable: each tools/cmd_*.cpp
// registers itself with R3_COMMAND and receives the arguments after its name.
#include <functional>
#include <string>
#include <vector>

namespace r3::tools {

using CommandFn = std::function<int(const std::vector<std::string>& args)>;

struct CommandInfo {
  std::string name;
  std::string summary;
  CommandFn run;
};

std::vector<CommandInfo>& commands();

struct CommandRegistrar {
  CommandRegistrar(std::string name, std::string summary, CommandFn fn) {
    commands().push_back({std::move(name), std::move(summary), std::move(fn)});
  }
};

}  // namespace r3::tools

#define R3_CONCAT_(a, b) a##b
#define R3_CONCAT(a, b) R3_CONCAT_(a, b)
#define R3_COMMAND(name, summary, fn) \
  static ::r3::tools::CommandRegistrar R3_CONCAT(r3_command_, __LINE__)(name, summary, fn)
