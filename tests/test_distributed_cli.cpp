// Registration spread over several workers, through the command line:
// `--device 0,0` (two contexts on one device) and `mpirun -n 2` give every
// tensor of the one-device run bit for bit, with the work really split
// (registered_per_worker in the metadata), the shared-encoder features crossing
// devices and ranks; bad device lists and a failing rank are clear errors that
// leave no output.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "model/checkpoint/safetensors.h"
#include "pipeline/distribution/mpi_session.h"
#include "tests/support/cli_run.h"
#include "tests/support/golden.h"
#include "tests/support/mpi_run.h"

namespace fs = std::filesystem;
using namespace r3;

namespace {

class DistributedCli : public r3::test::ScratchDirTest {
 protected:
  DistributedCli() : ScratchDirTest("r3_distributed_cli_") {}

  // The reconstruct arguments of golden case `golden` (8 images at 224, f32).
  std::string case_args(const std::string& golden, const std::string& regist3r_rel) {
    const std::string dir = r3::test::golden_path(golden);
    const std::string dust3r = r3::test::golden_path("dust3r_tiny/model.pth");
    const std::string regist3r = r3::test::golden_path(regist3r_rel);
    if (dir.empty() || dust3r.empty() || regist3r.empty()) return "";
    auto info = nlohmann::json::parse(std::ifstream(dir + "/case.json"));
    std::string args = "--quiet --size 224 --weights f32 --dust3r '" + dust3r + "' --regist3r '" + regist3r + "' --images";
    for (auto& name : info["images"]) args += " '" + dir + "/" + name.get<std::string>() + "'";
    return args;
  }

  static void expect_same_tensors(const std::string& a_path, const std::string& b_path) {
    const auto a = SafetensorsFile::open(a_path), b = SafetensorsFile::open(b_path);
    ASSERT_EQ(a.tensors.size(), b.tensors.size());
    for (const auto& [name, t] : a.tensors) {
      ASSERT_TRUE(b.tensors.count(name)) << name;
      const HostTensor& u = b.tensors.at(name);
      EXPECT_EQ(t.shape, u.shape) << name;
      EXPECT_TRUE(t.nbytes == u.nbytes && std::memcmp(t.data, u.data, t.nbytes) == 0) << name << " differs";
    }
  }

  // Every worker registered something: "4,3" -> {4, 3}.
  static std::vector<int> per_worker(const std::string& scene) {
    const auto f = SafetensorsFile::open(scene);
    std::vector<int> out;
    if (!f.metadata.count("registered_per_worker")) return out;
    std::stringstream ss(f.metadata.at("registered_per_worker"));
    for (std::string item; std::getline(ss, item, ',');) out.push_back(std::stoi(item));
    return out;
  }

  // `mpirun -n 2` on `regist3r reconstruct ARGS` under the fatal validation
  // layer (rank-specific `rank1_env` for rank 1).
  static r3::test::RunResult run_mpi(const std::string& args, const std::string& rank1_env = "") {
    const std::string bin = std::string(REGIST3R_BINARY) + " reconstruct " + args;
    return r3::test::run_command("REGIST3R_VALIDATION=fatal " + r3::test::mpirun_prefix() +
                                 " -x REGIST3R_VALIDATION -n 1 " + bin + " : -n 1 " +
                                 (rank1_env.empty() ? "" : "-x " + rank1_env + " ") + bin);
  }
};

#define R3_REQUIRE_CASE(args, golden, regist3r)                                            \
  const std::string args = case_args(golden, regist3r);                                    \
  if (args.empty()) {                                                                      \
    if (r3::test::in_ci()) FAIL() << "golden data missing under CI: " << golden;           \
    GTEST_SKIP() << "golden data not found: " << golden << " (set REGIST3R_GOLDEN_DIR)";   \
  }

}  // namespace

TEST_F(DistributedCli, TwoDevicesGiveTheOneDeviceOutput) {
  struct Case {
    std::string golden, regist3r, extra;
  };
  // The plain tree, the target encoder shared with DUSt3R (its features cross
  // to the second device), and a keyframe forest (its trees split at depth 0).
  for (const Case& c : {Case{"pipeline_tiny", "regist3r_tiny/model.pth", ""},
                        Case{"pipeline_shared_encoder", "pipeline_shared_encoder/regist3r.pth", ""},
                        Case{"pipeline_tiny", "regist3r_tiny/model.pth", " --keyframes 2"}}) {
    const std::string name = c.golden + (c.extra.empty() ? "" : "_keyframes");
    SCOPED_TRACE(name);
    R3_REQUIRE_CASE(case_args_only, c.golden, c.regist3r);
    const std::string args = case_args_only + c.extra;
    const auto one = tmp_ / (name + "_one"), two = tmp_ / (name + "_two");
    auto r = r3::test::run_reconstruct(args + " --device 0 --output '" + one.string() + "'");
    ASSERT_EQ(r.status, 0) << r.output;
    r = r3::test::run_reconstruct(args + " --device 0,0 --output '" + two.string() + "'");
    ASSERT_EQ(r.status, 0) << r.output;
    expect_same_tensors((one / "scene.safetensors").string(), (two / "scene.safetensors").string());
    const auto per = per_worker((two / "scene.safetensors").string());
    ASSERT_EQ(per.size(), 2u);
    EXPECT_GT(per[0], 0);
    EXPECT_GT(per[1], 0) << "the second device registered nothing";
    EXPECT_EQ(per[0] + per[1], 7);
  }
}

TEST_F(DistributedCli, TwoMpiRanksGiveTheOneProcessOutput) {
  R3_REQUIRE_MPIRUN();
  R3_REQUIRE_CASE(args, "pipeline_shared_encoder", "pipeline_shared_encoder/regist3r.pth");
  const auto one = tmp_ / "one", two = tmp_ / "ranks";
  auto r = r3::test::run_reconstruct(args + " --output '" + one.string() + "'");
  ASSERT_EQ(r.status, 0) << r.output;
  r = run_mpi(args + " --output '" + two.string() + "'");
  ASSERT_EQ(r.status, 0) << r.output;
  expect_same_tensors((one / "scene.safetensors").string(), (two / "scene.safetensors").string());
  const auto f = SafetensorsFile::open((two / "scene.safetensors").string());
  EXPECT_EQ(f.metadata.at("mpi_ranks"), "2");
  const auto per = per_worker((two / "scene.safetensors").string());
  ASSERT_EQ(per.size(), 2u);
  EXPECT_GT(per[1], 0) << "rank 1 registered nothing";
}

TEST_F(DistributedCli, AFailingRankEndsTheRunNamingIt) {
  R3_REQUIRE_MPIRUN();
  R3_REQUIRE_CASE(args, "pipeline_tiny", "regist3r_tiny/model.pth");
  const auto out = tmp_ / "out";
  // Rank 1 alone is sent to a device that does not exist.
  const auto r = run_mpi(args + " --output '" + out.string() + "'", "REGIST3R_DEVICE=no-such-device");
  EXPECT_NE(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("rank 1: "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("no-such-device"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out)) << "output left behind by a failed run";
}

TEST_F(DistributedCli, BadDeviceListsAreRefused) {
  R3_REQUIRE_CASE(args, "pipeline_tiny", "regist3r_tiny/model.pth");
  const auto out = tmp_ / "out";
  auto r = r3::test::run_reconstruct(args + " --device 0, --output '" + out.string() + "'");
  EXPECT_NE(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("--device"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("empty device name"), std::string::npos) << r.output;
  // The DUSt3R-dagger baseline (no --regist3r) on two devices.
  const std::string dust3r = r3::test::golden_path("dust3r_tiny/model.pth");
  r = r3::test::run_reconstruct("--quiet --size 224 --device 0,0 --dust3r '" + dust3r + "' --output '" + out.string() +
                                "' --images '" + r3::test::golden_path("pipeline_tiny") + "'");
  EXPECT_NE(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("several devices need --regist3r"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
}
