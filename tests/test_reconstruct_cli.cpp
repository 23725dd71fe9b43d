// `regist3r reconstruct` through the binary: small image sets, the baseline
// mode, and bad input (one-line errors, non-zero exit, nothing half-written).
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "model/checkpoint/safetensors.h"
#include "pipeline/reconstruction.h"
#include "runtime/context.h"
#include "tests/support/golden.h"

namespace fs = std::filesystem;
using namespace r3;

namespace {

struct RunResult {
  int status = -1;
  std::string output;  // stdout + stderr
};

// `env`: variable assignments put before the command ("A=1 B=2 ").
RunResult run(const std::string& args, const std::string& env = "") {
  auto log = fs::temp_directory_path() / ("r3_cli_" + std::to_string(::getpid()) + ".log");
  std::string cmd = env + r3::test::regist3r_command() + " reconstruct " + args + " > '" + log.string() + "' 2>&1";
  RunResult r;
  r.status = std::system(cmd.c_str());
  std::ifstream in(log);
  r.output.assign(std::istreambuf_iterator<char>(in), {});
  fs::remove(log);
  return r;
}

class ReconstructCli : public ::testing::Test {
 protected:
  void SetUp() override {
    tmp_ = fs::temp_directory_path() / ("r3_recon_" + std::to_string(::getpid()));
    fs::remove_all(tmp_);
    fs::create_directories(tmp_);
  }
  void TearDown() override { fs::remove_all(tmp_); }
  fs::path tmp_;
};

std::string q(const std::string& s) { return "'" + s + "'"; }

TEST_F(ReconstructCli, OneAndTwoImagesAndBaseline) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const std::string a = images + "/left01.jpg", b = images + "/left02.jpg";
  const std::string common = " --quiet --size 224 --dust3r " + q(dust3r);
  // One image: paired with itself for the bootstrap.
  auto one = run(common + " --regist3r " + q(regist3r) + " --output " + q((tmp_ / "one").string()) + " --images " + q(a));
  ASSERT_EQ(one.status, 0) << one.output;
  auto s1 = SafetensorsFile::open((tmp_ / "one" / "scene.safetensors").string());
  EXPECT_EQ(s1.at("pts3d").shape, (std::vector<int64_t>{1, 224, 224, 3}));
  EXPECT_EQ(s1.at("parent").view<int32_t>()[0], -1);
  // Two images, Regist3R and the DUSt3R-dagger baseline (no --regist3r).
  for (bool baseline : {false, true}) {
    auto out = tmp_ / (baseline ? "two_baseline" : "two");
    auto r = run(common + (baseline ? "" : " --regist3r " + q(regist3r)) + " --output " + q(out.string()) +
                 " --images " + q(a) + " " + q(b));
    ASSERT_EQ(r.status, 0) << r.output;
    auto s = SafetensorsFile::open((out / "scene.safetensors").string());
    auto parent = s.at("parent").view<int32_t>();
    EXPECT_EQ(int(parent[0] == -1) + int(parent[1] == -1), 1);
    EXPECT_EQ(s.metadata.at("mode"), baseline ? "dust3r-dagger" : "regist3r");
    for (float v : s.at("pts3d").to_float()) ASSERT_TRUE(std::isfinite(v));
    EXPECT_TRUE(fs::exists(out / "points.ply"));
    EXPECT_TRUE(fs::exists(out / "cameras.json"));
  }
  // Registering the child against its parent moves it into the parent's frame:
  // the two modes agree on the root and differ on the child.
  auto r1 = SafetensorsFile::open((tmp_ / "two" / "scene.safetensors").string());
  auto r2 = SafetensorsFile::open((tmp_ / "two_baseline" / "scene.safetensors").string());
  auto p1 = r1.at("pts3d").to_float(), p2 = r2.at("pts3d").to_float();
  const int root = r1.at("parent").view<int32_t>()[0] == -1 ? 0 : 1;
  const size_t per = p1.size() / 2;
  auto root_cmp = r3::test::compare({p1.data() + root * per, per}, {p2.data() + root * per, per});
  auto child_cmp = r3::test::compare({p1.data() + (1 - root) * per, per}, {p2.data() + (1 - root) * per, per});
  EXPECT_LT(root_cmp.rel, 1e-6) << root_cmp.str();
  EXPECT_GT(child_cmp.rel, 1e-3) << child_cmp.str();
}

// Without --batch, the batch `regist3r tune` stored for the device and image
// size; without an entry, 8; --batch overrides both.
TEST_F(ReconstructCli, BatchDefaultsToTheTunedBatch) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const auto devices = Context::list_devices();
  ASSERT_FALSE(devices.empty());
  const auto table = tmp_ / "tuning.json";
  nlohmann::json j = {{"format", 1},
                      {"devices", {{tuning_device_key(devices[0]),
                                    {{batch_shape_class(224, 224), {{"config", "batch=3"}, {"ms", 1.0}}}}}}}};
  std::ofstream(table) << j.dump();
  const std::string args = " --quiet --size 224 --dust3r " + q(dust3r) + " --regist3r " + q(regist3r) + " --images " +
                           q(images + "/left01.jpg") + " " + q(images + "/left02.jpg") + " " + q(images + "/left03.jpg");
  auto batch_of = [&](const std::string& name, const std::string& extra, const std::string& tuning) {
    auto r = run(args + extra + " --output " + q((tmp_ / name).string()),
                 "REGIST3R_DEVICE=0 REGIST3R_TUNING=" + q(tuning) + " ");
    EXPECT_EQ(r.status, 0) << r.output;
    return SafetensorsFile::open((tmp_ / name / "scene.safetensors").string()).metadata.at("batch");
  };
  EXPECT_EQ(batch_of("tuned", "", table.string()), "3");
  EXPECT_EQ(batch_of("untuned", "", "off"), "8");
  EXPECT_EQ(batch_of("given", " --batch 2", table.string()), "2");
}

// The DUSt3R-dagger baseline registers a level's pairs in batches: the same
// pointmaps as one pair at a time.
TEST_F(ReconstructCli, BaselineBatchesGiveTheSamePointmaps) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  std::string args = " --quiet --size 224 --tree spt --dust3r " + q(dust3r) + " --images";
  for (const char* name : {"left01.jpg", "left02.jpg", "left03.jpg", "left04.jpg", "left05.jpg"})
    args += " " + q(images + "/" + name);
  std::vector<std::vector<float>> pts;
  for (int batch : {1, 3}) {
    const auto out = tmp_ / ("baseline_b" + std::to_string(batch));
    auto r = run(args + " --batch " + std::to_string(batch) + " --output " + q(out.string()));
    ASSERT_EQ(r.status, 0) << r.output;
    auto scene = SafetensorsFile::open((out / "scene.safetensors").string());
    EXPECT_EQ(scene.metadata.at("mode"), "dust3r-dagger");
    pts.push_back(scene.at("pts3d").to_float());
  }
  auto cmp = r3::test::compare(pts[1], pts[0]);
  EXPECT_TRUE(cmp.within(1e-6)) << cmp.str();
}

TEST_F(ReconstructCli, BadInputIsAOneLineErrorAndNothingIsWritten) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const std::string out = (tmp_ / "out").string();
  auto expect_error = [&](const std::string& args, const std::string& needle) {
    auto r = run(" --quiet --size 224 --output " + q(out) + " " + args);
    EXPECT_NE(r.status, 0) << args;
    EXPECT_NE(r.output.find(needle), std::string::npos) << "expected '" << needle << "' in: " << r.output;
    EXPECT_FALSE(fs::exists(out)) << args;
    EXPECT_FALSE(fs::exists(out + ".partial")) << args;
  };
  const std::string models = " --dust3r " + q(dust3r) + " --regist3r " + q(regist3r);
  expect_error(models + " --images " + q((tmp_ / "missing").string()), "missing");
  fs::create_directories(tmp_ / "empty");
  expect_error(models + " --images " + q((tmp_ / "empty").string()), "empty");
  { std::ofstream(tmp_ / "broken.jpg") << "not a jpeg"; }
  expect_error(models + " --images " + q(images + "/left01.jpg") + " " + q((tmp_ / "broken.jpg").string()), "broken.jpg");
  expect_error(" --dust3r " + q(regist3r) + " --images " + q(images + "/left01.jpg"), "Regist3R checkpoint");
  expect_error(" --dust3r " + q(dust3r) + " --regist3r " + q(dust3r) + " --images " + q(images + "/left01.jpg"),
               "DUSt3R checkpoint");
  expect_error(models + " --tree xyz --images " + q(images + "/left01.jpg"), "xyz");
  // An existing output folder is refused without --overwrite and left alone.
  fs::create_directories(out);
  { std::ofstream(fs::path(out) / "keep.txt") << "user data"; }
  auto r = run(" --quiet --size 224 --output " + q(out) + models + " --images " + q(images + "/left01.jpg"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("--overwrite"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(fs::path(out) / "keep.txt"));
}

// A bad setting: the library's words name the setting and its value, the CLI
// adds the flag; nothing is written.
TEST_F(ReconstructCli, SettingErrorsPointAtTheFlag) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  const std::string out = (tmp_ / "out").string();
  auto expect_error = [&](const std::string& args, const std::vector<std::string>& needles) {
    auto r = run(" --quiet --dust3r " + q(dust3r) + " --output " + q(out) + args + " --images " +
                 q(images + "/left01.jpg"));
    EXPECT_EQ(WEXITSTATUS(r.status), 1) << args << ": " << r.output;
    for (auto& n : needles) EXPECT_NE(r.output.find(n), std::string::npos) << "expected '" << n << "' in: " << r.output;
    EXPECT_FALSE(fs::exists(out)) << args;
  };
  expect_error(" --size 224 --batch 0", {"batch size 0 must be >= 1", "--batch"});
  expect_error(" --size 300", {"image size 300 must be 512 or 224", "--size"});
  expect_error(" --size 224 --compress -2", {"compression passes -2", "--compress"});
  expect_error(" --size 224 --focal 0", {"focal length 0 px must be positive", "--focal"});
  expect_error(" --size 224 --conf-feedback ones", {"'ones'", "--conf-feedback"});
  expect_error(" --size 224 --max-points -1", {"--max-points"});
  expect_error(" --size 224 --weights f8", {"'f8'", "--weights"});
  expect_error(" --size 224 --root 4", {"root image 4 out of range: 1 images", "--root"});
}

// The usage text lists every flag the command takes, and every flag it lists
// (and every flag README.md's synopsis shows) is accepted.
TEST_F(ReconstructCli, UsageListsEveryFlag) {
  auto help = run(" --help");
  ASSERT_EQ(help.status, 0) << help.output;
  const std::string synopsis = help.output.substr(0, help.output.find("\n  --"));
  std::vector<std::pair<std::string, bool>> entries;  // flag, takes a value
  std::istringstream lines(help.output);
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind("  --", 0) != 0) continue;
    // "  --flag VALUE  help": a value follows after one space, the help after two or more.
    const size_t end = line.find(' ', 2);
    const std::string flag = line.substr(2, end == std::string::npos ? std::string::npos : end - 2);
    const bool takes_value = end != std::string::npos && end + 1 < line.size() && line[end + 1] != ' ';
    entries.push_back({flag, takes_value});
  }
  std::set<std::string> listed;
  for (auto& [flag, takes_value] : entries) listed.insert(flag);
  for (const char* documented : {"--images", "--dust3r", "--regist3r", "--output", "--size", "--tree", "--compress",
                                 "--root", "--batch", "--conf-feedback", "--focal", "--min-conf", "--max-points",
                                 "--no-consistent-shape", "--overwrite", "--quiet", "--device", "--weights", "--help"})
    EXPECT_TRUE(listed.count(documented)) << documented << " not in:\n" << help.output;
  for (auto& [flag, takes_value] : entries) {
    if (flag != "--help") {
      EXPECT_NE(synopsis.find(flag), std::string::npos) << flag << " not in the synopsis";
    }
    // Unknown flags are refused even with --help; a listed one must pass.
    auto r = run(flag + (takes_value ? " x" : "") + " --help");
    EXPECT_EQ(r.status, 0) << flag << ": " << r.output;
  }
  EXPECT_NE(run(" --no-such-flag --help").output.find("unknown option --no-such-flag"), std::string::npos);
}

}  // namespace
