// The inspect and convert commands, run as the user runs them.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "model/architecture/weight_schema.h"
#include "model/checkpoint/checkpoint.h"
#include "model/checkpoint/safetensors.h"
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

// inspect --read-all reads every weight byte: its checksum depends on the
// weights alone (a .pth and its safetensors copy agree) and changes with one
// byte of one weight.
TEST(CheckpointCli, InspectReadAllChecksumsTheWeights) {
  const std::string dir = test::scratch_dir("cli_read_all");
  const std::string pth = test::write_tiny_pth(dir, false, "linear");
  ASSERT_EQ(run("convert " + pth + " " + dir + "/same.safetensors").status, 0);
  auto checksum = [&](const std::string& path) {
    const CommandResult r = run("inspect --read-all " + path);
    EXPECT_EQ(r.status, 0) << r.out;
    EXPECT_NE(r.out.find("memory:       RssAnon:"), std::string::npos) << r.out;
    const size_t at = r.out.find("checksum:     ");
    return at == std::string::npos ? std::string() : r.out.substr(at + 14, 16);
  };
  const std::string a = checksum(pth), b = checksum(dir + "/same.safetensors");
  ASSERT_EQ(a.size(), 16u);
  EXPECT_EQ(a, b);
  // One weight byte changed (the last byte of the file is weight data).
  auto bytes = test::read_bytes(dir + "/same.safetensors");
  bytes.back() ^= std::byte(0x01);
  test::write_bytes(dir + "/changed.safetensors", bytes);
  EXPECT_NE(checksum(dir + "/changed.safetensors"), a);
  EXPECT_EQ(run("inspect " + pth).out.find("checksum"), std::string::npos);  // only with --read-all
  std::filesystem::remove_all(dir);
}

// make-random-checkpoint: the official widths at the given depths, the .pth
// loads back with the same weights as the safetensors, the seed decides the
// weights, and DUSt3R and Regist3R of one seed share the target encoder (what
// scripts/bench_reconstruct.sh relies on).
TEST(CheckpointCli, MakeRandomCheckpointLoadsBack) {
  const std::string dir = test::scratch_dir("cli_random");
  const std::string small = " --head linear --enc-depth 1 --dec-depth 1 --fp16";
  ASSERT_EQ(run("make-random-checkpoint --arch regist3r" + small + " --seed 3 --out " + dir + "/r.safetensors --pth " + dir +
                "/r.pth").status, 0);
  ASSERT_EQ(run("make-random-checkpoint --arch dust3r" + small + " --seed 3 --out " + dir + "/d.safetensors").status, 0);
  ASSERT_EQ(run("make-random-checkpoint --arch dust3r" + small + " --seed 4 --out " + dir + "/d4.safetensors").status, 0);
  const Checkpoint st = load_checkpoint(dir + "/r.safetensors"), pth = load_checkpoint(dir + "/r.pth");
  EXPECT_EQ(pth.desc, st.desc);
  EXPECT_EQ(st.desc.kind, ModelDescription::Kind::Regist3R);
  EXPECT_EQ(st.desc.enc_embed_dim, 1024);
  EXPECT_EQ(st.desc.dec_embed_dim, 768);
  EXPECT_EQ(st.desc.enc_depth, 1);
  EXPECT_EQ(st.desc.dec_depth, 1);
  for (const WeightSpec& spec : weight_schema(st.desc)) {
    const HostTensor &a = st.weight(spec.name), &b = pth.weight(spec.name);
    ASSERT_EQ(a.dtype, DType::F16) << spec.name;
    ASSERT_EQ(b.dtype, DType::F16) << spec.name;
    ASSERT_EQ(a.shape, spec.shape) << spec.name;
    ASSERT_EQ(b.shape, spec.shape) << spec.name;
    ASSERT_EQ(0, std::memcmp(a.data, b.data, a.nbytes)) << spec.name << " differs between the .pth and the .safetensors";
  }
  const Checkpoint d = load_checkpoint(dir + "/d.safetensors"), d4 = load_checkpoint(dir + "/d4.safetensors");
  EXPECT_EQ(d.desc.kind, ModelDescription::Kind::DUSt3R);
  size_t target_tensors = 0;
  bool seed_matters = false;
  for (const WeightSpec& spec : weight_schema_stage(d.desc, kStageTargetEncoder)) {
    const HostTensor &a = d.weight(spec.name), &b = st.weight(spec.name), &c = d4.weight(spec.name);
    ASSERT_EQ(a.nbytes, b.nbytes) << spec.name;
    EXPECT_EQ(0, std::memcmp(a.data, b.data, a.nbytes)) << spec.name << ": target encoders differ for one seed";
    seed_matters = seed_matters || std::memcmp(a.data, c.data, a.nbytes) != 0;
    ++target_tensors;
  }
  EXPECT_GT(target_tensors, 10u);
  EXPECT_TRUE(seed_matters) << "seeds 3 and 4 gave the same weights";
  std::filesystem::remove_all(dir);
}
