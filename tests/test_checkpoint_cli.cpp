// The inspect and convert commands, run as the user runs them.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>

#include "model/checkpoint/checkpoint.h"
#include "tests/checkpoint_fixtures.h"
#include "tests/support/golden.h"

using namespace r3;

namespace {

struct CommandResult {
  int status;
  std::string out;
};

CommandResult run(const std::string& args) {
  const std::string cmd = r3::test::regist3r_command() + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  CommandResult r{-1, ""};
  if (!p) return r;
  std::array<char, 4096> buf;
  while (size_t n = fread(buf.data(), 1, buf.size(), p)) r.out.append(buf.data(), n);
  const int st = pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

}  // namespace

TEST(CheckpointCli, InspectAndConvert) {
  const std::string dir = test::scratch_dir("cli");
  const std::string pth = test::write_tiny_pth(dir, true, "dpt");
  CommandResult r = run("inspect " + pth);
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("model:        Regist3R"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("layer_dims [4, 8, 12, 16]"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("ref_encoder"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("F32"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("weight table"), std::string::npos) << r.out;  // only with --tensors

  // The weight table: stage and device layout of each tensor.
  r = run("inspect --tensors " + pth);
  ASSERT_EQ(r.status, 0) << r.out;
  auto row = [&](const std::string& name) {
    const size_t at = r.out.find("  " + name + " ");
    return at == std::string::npos ? std::string() : r.out.substr(at, r.out.find('\n', at) - at);
  };
  EXPECT_NE(row("downstream_head.dpt.head.0.weight").find("head"), std::string::npos) << r.out;
  EXPECT_NE(row("downstream_head.dpt.head.0.weight").find("conv2d"), std::string::npos) << r.out;
  EXPECT_NE(row("enc_blocks_ref.0.mlp.fc1.weight").find("reference encoder"), std::string::npos) << r.out;
  EXPECT_NE(row("enc_blocks_ref.0.mlp.fc1.weight").find("linear"), std::string::npos) << r.out;
  EXPECT_NE(row("patch_embed.proj.weight").find("plain"), std::string::npos) << r.out;

  r = run("convert " + pth + " " + dir + "/h.safetensors --fp16");
  ASSERT_EQ(r.status, 0) << r.out;
  const Checkpoint c = load_checkpoint(dir + "/h.safetensors");
  EXPECT_EQ(c.weight("enc_blocks.0.attn.qkv.weight").dtype, DType::F16);
  EXPECT_EQ(c.desc, load_checkpoint(pth).desc);
  r = run("inspect --json " + dir + "/h.safetensors");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_EQ(ModelDescription::from_json(r.out), c.desc);
  std::filesystem::remove_all(dir);
}

TEST(CheckpointCli, FailuresAreOneLine) {
  const std::string dir = test::scratch_dir("cli_fail");
  test::write_bytes(dir + "/junk.pth", std::vector<std::byte>(64, std::byte('x')));
  for (const std::string& target : {dir + "/junk.pth", dir + "/missing.pth", dir}) {
    const CommandResult r = run("inspect " + target);
    EXPECT_NE(r.status, 0) << target;
    EXPECT_EQ(r.out.rfind("regist3r inspect: error: ", 0), 0u) << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  }
  std::filesystem::remove_all(dir);
}
