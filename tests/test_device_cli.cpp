// `regist3r devices` and `version`, and the environment every command reads
// (REGIST3R_DEVICE, REGIST3R_PIPELINE_CACHE), through the binary.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cctype>
#include <cstdlib>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <vector>

#include "model/checkpoint/safetensors.h"
#include "tests/support/golden.h"

namespace fs = std::filesystem;
using namespace r3;

namespace {

struct CommandResult {
  int status = -1;
  std::string out;  // stdout + stderr
};

CommandResult run_shell(const std::string& cmd) {
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  CommandResult r;
  if (!p) return r;
  std::array<char, 4096> buf;
  while (size_t n = fread(buf.data(), 1, buf.size(), p)) r.out.append(buf.data(), n);
  const int st = pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

// `env`: variable assignments put before the command ("A=1 B=2 ").
CommandResult run(const std::string& args, const std::string& env = "") {
  return run_shell(env + r3::test::regist3r_command() + " " + args);
}

std::string q(const std::string& s) { return "'" + s + "'"; }

// deviceName of each device in `vulkaninfo --summary` (vulkan-tools), in order.
std::vector<std::string> vulkaninfo_device_names() {
  const CommandResult r = run_shell("vulkaninfo --summary");
  std::vector<std::string> names;
  std::istringstream lines(r.out);
  for (std::string line; std::getline(lines, line);) {
    const size_t key = line.find("deviceName");
    if (key == std::string::npos) continue;
    const size_t eq = line.find("= ", key);
    if (eq != std::string::npos) names.push_back(line.substr(eq + 2));
  }
  return names;
}

// The device list agrees with the Vulkan loader's own tool: every device, in
// order, with its index and name.
TEST(DevicesCli, ListsTheDevicesVulkaninfoSees) {
  if (run_shell("command -v vulkaninfo").status != 0) {
    if (r3::test::in_ci()) FAIL() << "vulkaninfo is not installed (apt-get install vulkan-tools) but CI=true";
    GTEST_SKIP() << "vulkaninfo not found; install the Debian package `vulkan-tools` to run this check";
  }
  const auto names = vulkaninfo_device_names();
  ASSERT_FALSE(names.empty()) << "vulkaninfo lists no device";
  const CommandResult r = run("devices");
  ASSERT_EQ(r.status, 0) << r.out;
  for (size_t i = 0; i < names.size(); ++i)
    EXPECT_NE(r.out.find("[" + std::to_string(i) + "] " + names[i] + " ("), std::string::npos)
        << names[i] << " not listed as device " << i << " in:\n" << r.out;
  EXPECT_EQ(r.out.find("[" + std::to_string(names.size()) + "] "), std::string::npos) << "more devices than vulkaninfo:\n" << r.out;
  for (const char* line : {"    driver: ", "    memory heaps:", "    kernel variants: linear auto = ", "    kernel tuning: "})
    EXPECT_NE(r.out.find(line), std::string::npos) << line << " missing from:\n" << r.out;
}

TEST(DevicesCli, VersionIsTheProjectVersion) {
  const CommandResult r = run("version");
  EXPECT_EQ(r.status, 0);
  EXPECT_EQ(r.out, std::string("regist3r-vk ") + REGIST3R_PROJECT_VERSION + "\n");
}

// REGIST3R_DEVICE picks the device by index or name substring (the device
// that ran is recorded in forward's output), --device wins over it, and an
// unknown one is an error naming it.
TEST(DevicesCli, DeviceFromTheEnvironment) {
  R3_REQUIRE_GOLDEN(dir, "dust3r_tiny");
  const auto names = vulkaninfo_device_names();
  if (names.empty()) {
    if (r3::test::in_ci()) FAIL() << "vulkaninfo lists no device (apt-get install vulkan-tools) but CI=true";
    GTEST_SKIP() << "vulkaninfo not found or lists no device";
  }
  const std::string out = (fs::temp_directory_path() / ("r3_device_env_" + std::to_string(::getpid()) + ".safetensors")).string();
  const std::string forward = "forward --model " + q(dir + "/model.pth") + " --inputs " + q(dir + "/inputs.safetensors") +
                              " --output " + q(out);
  const size_t last = names.size() - 1;
  // Index, and a lower-case substring of the name (case-insensitive).
  std::string fragment = names[last].substr(0, 4);
  for (auto& c : fragment) c = char(std::tolower(static_cast<unsigned char>(c)));
  for (const std::string& env : {std::to_string(last), fragment}) {
    SCOPED_TRACE("REGIST3R_DEVICE=" + env);
    fs::remove(out);
    const CommandResult r = run(forward, "REGIST3R_DEVICE=" + q(env) + " ");
    ASSERT_EQ(r.status, 0) << r.out;
    if (env == fragment && names.size() > 1) continue;  // a substring may match an earlier device too
    EXPECT_EQ(SafetensorsFile::open(out).metadata.at("device"), names[last]);
  }
  const CommandResult bad = run(forward, "REGIST3R_DEVICE=no-such-device-xyz ");
  EXPECT_EQ(bad.status, 1) << bad.out;
  EXPECT_NE(bad.out.find("no-such-device-xyz"), std::string::npos) << bad.out;
  // --device over the environment.
  fs::remove(out);
  const CommandResult flag = run(forward + " --device " + std::to_string(last), "REGIST3R_DEVICE=no-such-device-xyz ");
  EXPECT_EQ(flag.status, 0) << flag.out;
  fs::remove(out);
}

// The pipeline cache: by default $XDG_CACHE_HOME/regist3r/pipeline_cache.bin,
// REGIST3R_PIPELINE_CACHE=PATH writes PATH instead, =off writes nothing.
TEST(DevicesCli, PipelineCacheLocation) {
  R3_REQUIRE_GOLDEN(dir, "dust3r_tiny");
  const fs::path tmp = fs::temp_directory_path() / ("r3_pipeline_cache_" + std::to_string(::getpid()));
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  const std::string forward = "forward --model " + q(dir + "/model.pth") + " --inputs " + q(dir + "/inputs.safetensors") +
                              " --output " + q((tmp / "out.safetensors").string());
  auto files_under = [](const fs::path& p) {
    size_t n = 0;
    if (fs::exists(p))
      for (const auto& e : fs::recursive_directory_iterator(p)) n += e.is_regular_file();
    return n;
  };
  const fs::path xdg = tmp / "xdg";
  fs::create_directories(xdg);
  // Mesa keeps its shader cache where it was (it also follows XDG_CACHE_HOME),
  // so the kernels are not compiled afresh. (The validation layer writes its
  // own cache under XDG_CACHE_HOME too, so only regist3r/ is counted.)
  const char* xdg_now = std::getenv("XDG_CACHE_HOME");
  const char* home = std::getenv("HOME");
  const std::string mesa_dir = xdg_now && *xdg_now ? xdg_now : std::string(home ? home : "/tmp") + "/.cache";
  const std::string xdg_env =
      "MESA_SHADER_CACHE_DIR=" + q(mesa_dir) + " XDG_CACHE_HOME=" + q(xdg.string()) + " REGIST3R_TUNING=off ";
  // Default location.
  CommandResult r = run(forward, xdg_env);
  ASSERT_EQ(r.status, 0) << r.out;
  const fs::path default_cache = xdg / "regist3r" / "pipeline_cache.bin";
  ASSERT_TRUE(fs::exists(default_cache)) << r.out;
  EXPECT_GT(fs::file_size(default_cache), 0u);
  // A path of one's own; the default location is not touched.
  fs::remove_all(xdg / "regist3r");
  const fs::path own = tmp / "own_cache.bin";
  r = run(forward, xdg_env + "REGIST3R_PIPELINE_CACHE=" + q(own.string()) + " ");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_TRUE(fs::exists(own));
  EXPECT_GT(fs::file_size(own), 0u);
  EXPECT_EQ(files_under(xdg / "regist3r"), 0u);
  // Off: nothing written.
  r = run(forward, xdg_env + "REGIST3R_PIPELINE_CACHE=off ");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_EQ(files_under(xdg / "regist3r"), 0u);
  fs::remove_all(tmp);
}

}  // namespace
