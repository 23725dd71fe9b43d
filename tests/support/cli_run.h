#pragma once
// Running `regist3r` (reconstruct, eval, ...) from a test and a scratch folder per test: the
// command-line tests' shared plumbing (header only, no Vulkan).
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "tests/support/golden.h"

namespace r3::test {

struct RunResult {
  int status = -1;      // std::system's status (WEXITSTATUS for the exit code)
  std::string output;   // stdout + stderr
};

// `regist3r ARGS` (a subcommand and its arguments) under the fatal validation
// layer; `env`: variable assignments put before the command ("A=1 B=2 ").
inline RunResult run_regist3r(const std::string& args, const std::string& env = "") {
  namespace fs = std::filesystem;
  const auto log = fs::temp_directory_path() / ("r3_cli_" + std::to_string(::getpid()) + ".log");
  const std::string cmd = env + regist3r_command() + " " + args + " > '" + log.string() + "' 2>&1";
  RunResult r;
  r.status = std::system(cmd.c_str());
  std::ifstream in(log);
  r.output.assign(std::istreambuf_iterator<char>(in), {});
  fs::remove(log);
  return r;
}

// `regist3r reconstruct ARGS`, as run_regist3r.
inline RunResult run_reconstruct(const std::string& args, const std::string& env = "") {
  return run_regist3r("reconstruct " + args, env);
}

// A fresh, empty folder per test (`prefix` + the process id), removed afterwards.
class ScratchDirTest : public ::testing::Test {
 protected:
  explicit ScratchDirTest(std::string prefix) : prefix_(std::move(prefix)) {}
  void SetUp() override {
    tmp_ = std::filesystem::temp_directory_path() / (prefix_ + std::to_string(::getpid()));
    std::filesystem::remove_all(tmp_);
    std::filesystem::create_directories(tmp_);
  }
  void TearDown() override { std::filesystem::remove_all(tmp_); }
  std::filesystem::path tmp_;

 private:
  std::string prefix_;
};

}  // namespace r3::test
