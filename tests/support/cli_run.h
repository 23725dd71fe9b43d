#pragma once
// Running `regist3r` (reconstruct, eval, ...) from a test and a scratch folder per test: the
// command-line tests' shared plumbing (header only, no Vulkan).
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>

#include "tests/support/golden.h"
#include "tests/support/scratch_dir.h"

namespace r3::test {

struct RunResult {
  int status = -1;      // std::system's status (WEXITSTATUS for the exit code)
  std::string output;   // stdout + stderr
};

// A shell command line with its stdout and stderr captured (through a log file).
inline RunResult run_command(const std::string& command) {
  namespace fs = std::filesystem;
  const auto log = fs::temp_directory_path() / ("r3_cli_" + std::to_string(::getpid()) + ".log");
  const std::string cmd = command + " > '" + log.string() + "' 2>&1";
  RunResult r;
  r.status = std::system(cmd.c_str());
  std::ifstream in(log);
  r.output.assign(std::istreambuf_iterator<char>(in), {});
  fs::remove(log);
  return r;
}

// `regist3r ARGS` (a subcommand and its arguments) under the fatal validation
// layer; `env`: variable assignments put before the command ("A=1 B=2 ").
inline RunResult run_regist3r(const std::string& args, const std::string& env = "") {
  return run_command(env + regist3r_command() + " " + args);
}

// `regist3r reconstruct ARGS`, as run_regist3r.
inline RunResult run_reconstruct(const std::string& args, const std::string& env = "") {
  return run_regist3r("reconstruct " + args, env);
}

// A fixture with a fresh, empty folder per test (scratch_dir.h), `tmp_`.
class ScratchDirTest : public ::testing::Test {
 protected:
  explicit ScratchDirTest(std::string prefix) : prefix_(std::move(prefix)) {}
  void SetUp() override {
    dir_.emplace(prefix_);
    tmp_ = dir_->path();
  }
  void TearDown() override { dir_.reset(); }
  std::filesystem::path tmp_;

 private:
  std::string prefix_;
  std::optional<ScratchDir> dir_;
};

}  // namespace r3::test
