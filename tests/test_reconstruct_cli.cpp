// `regist3r reconstruct` through the binary: small image sets, the baseline
// mode, and bad input (one-line errors, non-zero exit, nothing half-written).
#include <gtest/gtest.h>

#include <pty.h>
#include <sys/wait.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "model/checkpoint/safetensors.h"
#include "pipeline/reconstruction.h"
#include "runtime/context.h"
#include "pipeline/geometry/focal.h"
#include "tests/checkpoint_fixtures.h"
#include "tests/support/cli_run.h"
#include "tests/support/golden.h"

namespace fs = std::filesystem;
using namespace r3;

namespace {

using r3::test::RunResult;

RunResult run(const std::string& args, const std::string& env = "") { return r3::test::run_reconstruct(args, env); }

class ReconstructCli : public r3::test::ScratchDirTest {
 protected:
  ReconstructCli() : ScratchDirTest("r3_recon_") {}
};

std::string q(const std::string& s) { return "'" + s + "'"; }

// The command run with stdout and stderr on a pseudo-terminal of `columns`
// (raw: no newline translation), as a person at a terminal would see it.
RunResult run_on_terminal(const std::string& args, int columns = 120) {
  const std::string cmd = r3::test::regist3r_command() + " reconstruct " + args;
  winsize ws{};
  ws.ws_col = static_cast<unsigned short>(columns);
  ws.ws_row = 40;
  termios raw{};
  cfmakeraw(&raw);
  int master = -1;
  RunResult r;
  const pid_t pid = forkpty(&master, nullptr, &raw, &ws);
  if (pid < 0) {
    ADD_FAILURE() << "forkpty: " << std::strerror(errno);
    return r;
  }
  if (pid == 0) {
    execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  char buf[4096];
  for (;;) {
    const ssize_t n = ::read(master, buf, sizeof buf);
    if (n > 0) {
      r.output.append(buf, size_t(n));
    } else if (n < 0 && errno == EINTR) {
      continue;
    } else {
      break;  // EIO once the command has exited and closed the terminal
    }
  }
  ::close(master);
  ::waitpid(pid, &r.status, 0);
  return r;
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  return lines;
}

size_t count_of(const std::string& text, const std::string& needle) {
  size_t n = 0;
  for (size_t at = text.find(needle); at != std::string::npos; at = text.find(needle, at + needle.size())) ++n;
  return n;
}

// The stages of a Regist3R run, in order.
const std::vector<std::string> kStages = {"checkpoints", "load", "encode", "affinity", "tree",
                                          "DUSt3R", "Regist3R", "PnP", "export"};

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
    // One line: the error, and nothing else (--quiet; no progress, no warning).
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    EXPECT_EQ(r.output.rfind("regist3r reconstruct: error: ", 0), 0u) << r.output;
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
                                 "--no-consistent-shape", "--overwrite", "--skip-bad-images", "--quiet", "--device",
                                 "--weights", "--help"})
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

// The first `n` images of pipeline_tiny, quoted for the command line.
std::string tiny_images(const std::string& dir, int n) {
  static const char* names[] = {"left01.jpg", "left02.jpg", "left03.jpg", "left04.jpg",
                                "left05.jpg", "left06.jpg", "left07.jpg", "left09.jpg"};
  std::string out;
  for (int i = 0; i < n; ++i) out += " " + q(dir + "/" + names[i]);
  return out;
}

std::string file_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Anything beside `dir` that a run left behind: DIR.partial, DIR.old-PID.
std::vector<std::string> leftovers(const fs::path& dir) {
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(dir.parent_path())) {
    const std::string name = e.path().filename().string();
    if (name != dir.filename().string() && name.rfind(dir.filename().string(), 0) == 0) found.push_back(name);
  }
  return found;
}

// Atomic output (README: written as DIR.partial and renamed at the end).
// Writing is made to fail by a file-size limit: with SIGXFSZ ignored, the
// reservation of the per-image stores (300 KB and more for two images) fails with
// EFBIG and the command reports it; with the signal at its default, the
// process is killed mid-write, as in a crash. The pipeline cache is off in the limited runs, so
// only the output folder is written.
class AtomicOutput : public ReconstructCli {
 protected:
  // A reconstruct command line for two tiny images into `out`.
  std::string args(const fs::path& out, const std::string& extra = "") {
    return " --quiet --size 224 --dust3r " + q(dust3r_) + " --regist3r " + q(regist3r_) + " --output " + q(out.string()) +
           extra + " --images" + tiny_images(images_, 2);
  }
  void SetUp() override {
    ReconstructCli::SetUp();
    images_ = r3::test::golden_path("pipeline_tiny");
    dust3r_ = r3::test::golden_path("dust3r_tiny/model.pth");
    regist3r_ = r3::test::golden_path("regist3r_tiny/model.pth");
  }
  // 128-256 KB (sh counts 512- or 1024-byte blocks): the log fits, the scene does not.
  static constexpr const char* kWriteFails = "ulimit -f 256; trap '' XFSZ; REGIST3R_PIPELINE_CACHE=off ";
  static constexpr const char* kKilledMidWrite = "ulimit -f 256; REGIST3R_PIPELINE_CACHE=off ";
  std::string images_, dust3r_, regist3r_;
};

TEST_F(AtomicOutput, AFailedOverwriteKeepsTheOldFolder) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const fs::path out = tmp_ / "scene";
  auto first = run(args(out));
  ASSERT_EQ(first.status, 0) << first.output;
  const std::string scene_before = file_text(out / "scene.safetensors");
  { std::ofstream(out / "user_notes.txt") << "kept"; }
  auto failed = run(args(out, " --overwrite"), kWriteFails);
  EXPECT_EQ(WEXITSTATUS(failed.status), 1) << failed.output;
  // The error is the last line, once (the PnP warnings of random weights come before it).
  const size_t error_at = failed.output.find("regist3r reconstruct: error: ");
  ASSERT_NE(error_at, std::string::npos) << failed.output;
  EXPECT_EQ(failed.output.find('\n', error_at), failed.output.size() - 1) << failed.output;
  // The first file over the limit: a store of per-image results in DIR.partial (the images' colours),
  // reserved whole when it is made (as a full disk would fail it), named in the error.
  EXPECT_NE(failed.output.find("scene.partial/images.r3store: cannot reserve", error_at), std::string::npos)
      << failed.output;
  // The old folder is untouched and nothing is left beside it.
  EXPECT_EQ(file_text(out / "scene.safetensors"), scene_before);
  EXPECT_TRUE(fs::exists(out / "user_notes.txt"));
  EXPECT_EQ(leftovers(out), std::vector<std::string>{});
}

TEST_F(AtomicOutput, ASuccessfulOverwriteReplacesTheFolder) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const fs::path out = tmp_ / "scene";
  ASSERT_EQ(run(args(out)).status, 0);
  { std::ofstream(out / "user_notes.txt") << "replaced"; }
  fs::create_directories(out / "sparse" / "old_model");
  auto again = run(args(out, " --overwrite --tree spt"));
  ASSERT_EQ(again.status, 0) << again.output;
  EXPECT_FALSE(fs::exists(out / "user_notes.txt"));
  EXPECT_FALSE(fs::exists(out / "sparse" / "old_model"));
  EXPECT_EQ(SafetensorsFile::open((out / "scene.safetensors").string()).metadata.at("tree"), "SPT");
  EXPECT_EQ(leftovers(out), std::vector<std::string>{});
}

TEST_F(AtomicOutput, ACrashLeavesOnlyDirPartialAndTheNextRunIgnoresIt) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const fs::path out = tmp_ / "scene";
  auto crashed = run(args(out), kKilledMidWrite);
  EXPECT_NE(crashed.status, 0) << crashed.output;
  // Killed while writing: no DIR that looks complete, only DIR.partial.
  EXPECT_FALSE(fs::exists(out));
  ASSERT_TRUE(fs::is_directory(out.string() + ".partial")) << crashed.output;
  { std::ofstream(out.string() + ".partial/stale.txt") << "from the crash"; }
  auto next = run(args(out));
  ASSERT_EQ(next.status, 0) << next.output;
  EXPECT_TRUE(fs::exists(out / "scene.safetensors"));
  EXPECT_FALSE(fs::exists(out / "stale.txt"));
  EXPECT_EQ(leftovers(out), std::vector<std::string>{});
}

// Out of device memory (REGIST3R_MEMORY_LIMIT_MIB caps the heap): the error
// names what did not fit and what to try, exit code 1, nothing written.
TEST_F(ReconstructCli, OutOfDeviceMemory) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const fs::path out = tmp_ / "oom";
  auto r = run(" --quiet --size 224 --batch 2 --weights f32 --dust3r " + q(dust3r) + " --regist3r " + q(regist3r) +
                   " --output " + q(out.string()) + " --images" + tiny_images(images, 3),
               "REGIST3R_MEMORY_LIMIT_MIB=1 ");
  EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
  EXPECT_EQ(r.output.rfind("regist3r reconstruct: error: ", 0), 0u) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  for (const char* needle : {"out of device memory", "batch size 2", "(try --batch 1"})
    EXPECT_NE(r.output.find(needle), std::string::npos) << "expected '" << needle << "' in: " << r.output;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
  // A bad limit is refused by name.
  r = run(" --quiet --size 224 --dust3r " + q(dust3r) + " --output " + q(out.string()) + " --images" +
              tiny_images(images, 1),
          "REGIST3R_MEMORY_LIMIT_MIB=lots ");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("REGIST3R_MEMORY_LIMIT_MIB='lots'"), std::string::npos) << r.output;
}

// With the tiny random networks every raw confidence stays below 6 (the
// official run stores the identity for each), so at the default --min-conf
// every image fails PnP: one warning names them all (the reasons are in the
// metadata), the summary counts them, pnp_failed lists each with its reason,
// world_from_cam is NaN and cameras.json and the COLMAP model leave them out.
TEST_F(ReconstructCli, PnpFailuresAreReported) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const fs::path out = tmp_ / "failed";
  auto r = run(" --size 224 --dust3r " + q(dust3r) + " --regist3r " + q(regist3r) + " --output " + q(out.string()) +
               " --images" + tiny_images(images, 3));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("3 images, root "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(", 3 PnP failure(s);"), std::string::npos) << r.output;
  auto scene = SafetensorsFile::open((out / "scene.safetensors").string());
  const auto failed = nlohmann::json::parse(scene.metadata.at("pnp_failed"));
  ASSERT_EQ(failed.size(), 3u) << failed.dump();
  for (const char* name : {"left01.jpg", "left02.jpg", "left03.jpg"}) {
    std::string reason;
    for (auto& f : failed)
      if (f.at("name") == name) reason = f.at("reason").get<std::string>();
    EXPECT_FALSE(reason.empty()) << name << " not in " << failed.dump();
    // All of them failed: no per-image warning, the one summary line names each.
    EXPECT_EQ(r.output.find(std::string("warning: PnP failed for ") + name + ": "), std::string::npos) << r.output;
  }
  const size_t summary = r.output.find("\nwarning: PnP failed for all 3 images (left01.jpg, left02.jpg, left03.jpg;");
  EXPECT_NE(summary, std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("warning: PnP failed", summary + 2), std::string::npos) << "said more than once: " << r.output;
  for (uint8_t ok : scene.at("pnp_ok").view<uint8_t>()) EXPECT_EQ(ok, 0);
  for (float v : scene.at("world_from_cam").to_float()) EXPECT_TRUE(std::isnan(v));
  EXPECT_EQ(nlohmann::json::parse(std::ifstream(out / "cameras.json")).at("images"), nlohmann::json::array());
  EXPECT_FALSE(fs::exists(out / "sparse" / "0" / "images.txt"));
}

// scene.safetensors and cameras.json hold what the README's output table
// says, with the values of this run: depth per the tree, focal as given or
// the Weiszfeld estimate from the root pointmap, the cameras.json keys.
TEST_F(ReconstructCli, SceneAndCamerasHoldTheReadmeFields) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  // --min-conf 0: every pixel goes to PnP, so cameras.json has entries.
  const std::string common = " --quiet --size 224 --min-conf 0 --dust3r " + q(dust3r) + " --regist3r " + q(regist3r) +
                             " --images" + tiny_images(images, 4);
  ASSERT_EQ(run(common + " --output " + q((tmp_ / "estimated").string())).status, 0);
  auto r = run(common + " --focal 123.5 --output " + q((tmp_ / "given").string()));
  ASSERT_EQ(r.status, 0) << r.output;
  for (const char* name : {"estimated", "given"}) {
    SCOPED_TRACE(name);
    const fs::path out = tmp_ / name;
    auto scene = SafetensorsFile::open((out / "scene.safetensors").string());
    const auto parent = scene.at("parent").view<int32_t>(), depth = scene.at("depth").view<int32_t>();
    ASSERT_EQ(scene.at("depth").shape, (std::vector<int64_t>{4}));
    for (size_t i = 0; i < 4; ++i) {
      int d = 0;
      for (int p = parent[i]; p >= 0; p = parent[size_t(p)]) ++d;
      EXPECT_EQ(depth[i], d) << "image " << i;
    }
    ASSERT_EQ(scene.at("focal").shape, (std::vector<int64_t>{1}));
    const float focal = scene.at("focal").view<float>()[0];
    const int root = std::stoi(scene.metadata.at("root"));
    EXPECT_EQ(parent[size_t(root)], -1);
    if (std::string(name) == "given") {
      EXPECT_EQ(focal, 123.5f);
      EXPECT_EQ(scene.metadata.at("focal_estimated"), "false");
    } else {
      const auto pts = scene.at("pts3d").to_float();
      const size_t per = 224 * 224 * 3;
      EXPECT_EQ(focal, float(estimate_focal_weiszfeld(pts.data() + size_t(root) * per, 224, 224)));
      EXPECT_EQ(scene.metadata.at("focal_estimated"), "true");
    }
    // cameras.json: exactly the keys of the README's table.
    const auto file = nlohmann::json::parse(std::ifstream(out / "cameras.json"));
    std::set<std::string> top;
    for (auto& [k, v] : file.items()) top.insert(k);
    EXPECT_EQ(top, (std::set<std::string>{"images", "convention"}));
    const auto& cams = file.at("images");
    ASSERT_TRUE(cams.is_array());
    ASSERT_FALSE(cams.empty()) << "no image registered with --min-conf 0";
    std::set<std::string> keys, original_keys;
    for (auto& [k, v] : cams[0].items()) keys.insert(k);
    for (auto& [k, v] : cams[0].at("original").items()) original_keys.insert(k);
    EXPECT_EQ(keys, (std::set<std::string>{"name", "width", "height", "fx", "fy", "cx", "cy", "world_from_cam", "original"}));
    EXPECT_EQ(original_keys,
              (std::set<std::string>{"width", "height", "scale_x", "scale_y", "offset_x", "offset_y"}));
    EXPECT_EQ(cams[0].at("width"), 224);
    EXPECT_EQ(float(cams[0].at("fx").get<double>()), focal);  // scene.safetensors holds it in float32
    EXPECT_EQ(cams[0].at("cx").get<double>(), 112.0);  // W / 2, the principal point PnP used
    EXPECT_EQ(cams[0].at("world_from_cam").size(), 4u);
    EXPECT_EQ(cams[0].at("original").at("width"), 640);  // the golden images are 640x480
  }
  // The README's row names the same keys.
  const std::string readme = file_text(fs::path(REGIST3R_SOURCE_DIR) / "README.md");
  const size_t row = readme.find("| `cameras.json` |");
  ASSERT_NE(row, std::string::npos);
  const std::string line = readme.substr(row, readme.find('\n', row) - row);
  for (const char* key : {"`images`", "`convention`", "name", "width", "height", "fx", "fy", "cx", "cy", "world_from_cam",
                          "original", "scale_x", "scale_y", "offset_x", "offset_y"})
    EXPECT_NE(line.find(key), std::string::npos) << key << " not in the README row: " << line;
}

// --root I: image I is the root (world = its camera frame), and the tree is
// the one built from the affinity with that root.
TEST_F(ReconstructCli, RootFlag) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const std::string common = " --quiet --size 224 --dust3r " + q(dust3r) + " --regist3r " + q(regist3r) + " --images" +
                             tiny_images(images, 4);
  ASSERT_EQ(run(common + " --output " + q((tmp_ / "default").string())).status, 0);
  const auto def = SafetensorsFile::open((tmp_ / "default" / "scene.safetensors").string());
  const int default_root = std::stoi(def.metadata.at("root"));
  const int root = (default_root + 1) % 4;
  auto r = run(common + " --root " + std::to_string(root) + " --output " + q((tmp_ / "rooted").string()));
  ASSERT_EQ(r.status, 0) << r.output;
  const auto scene = SafetensorsFile::open((tmp_ / "rooted" / "scene.safetensors").string());
  EXPECT_EQ(scene.metadata.at("root"), std::to_string(root));
  const auto parent = scene.at("parent").view<int32_t>(), depth = scene.at("depth").view<int32_t>();
  EXPECT_EQ(parent[size_t(root)], -1);
  EXPECT_EQ(depth[size_t(root)], 0);
  for (int i = 0; i < 4; ++i) {
    if (i != root) {
      EXPECT_GE(parent[size_t(i)], 0) << i;
    }
  }
  // The world is the root's camera frame: its pointmap has positive depth.
  const auto pts = scene.at("pts3d").to_float();
  const size_t per = 224 * 224 * 3;
  double z = 0;
  for (size_t k = 2; k < per; k += 3) z += pts[size_t(root) * per + k];
  EXPECT_GT(z, 0);
  EXPECT_NE(def.at("pts3d").to_float(), pts);
}

// --no-consistent-shape: at 224 every image is a 224x224 crop, so it changes
// nothing; at 512 images of different aspect ratios are refused by name,
// where the default squashes them to the first image's shape.
TEST_F(ReconstructCli, NoConsistentShape) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(preprocess, "preprocess");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const std::string models = " --quiet --dust3r " + q(dust3r) + " --regist3r " + q(regist3r);
  for (const char* name : {"consistent", "independent"}) {
    auto r = run(models + " --size 224" + (std::string(name) == "independent" ? " --no-consistent-shape" : "") +
                 " --output " + q((tmp_ / name).string()) + " --images" + tiny_images(images, 3));
    ASSERT_EQ(r.status, 0) << r.output;
  }
  EXPECT_EQ(file_text(tmp_ / "consistent" / "points.ply"), file_text(tmp_ / "independent" / "points.ply"));
  EXPECT_EQ(SafetensorsFile::open((tmp_ / "consistent" / "scene.safetensors").string()).at("pts3d").to_float(),
            SafetensorsFile::open((tmp_ / "independent" / "scene.safetensors").string()).at("pts3d").to_float());
  const std::string mixed = " --images " + q(preprocess + "/left01.jpg") + " " + q(preprocess + "/gen_portrait.png");
  const fs::path out = tmp_ / "mixed";
  auto refused = run(models + " --size 512 --no-consistent-shape --output " + q(out.string()) + mixed);
  EXPECT_EQ(WEXITSTATUS(refused.status), 1) << refused.output;
  EXPECT_NE(refused.output.find("gen_portrait.png"), std::string::npos) << refused.output;
  EXPECT_EQ(std::count(refused.output.begin(), refused.output.end(), '\n'), 1) << refused.output;
  EXPECT_FALSE(fs::exists(out));
}

// --size 512 end to end: the images/ folder holds the processed images, which
// are the official load_images(..., 512, consistent_shape=True) output
// (golden/preprocess 512c), bit for bit as in test_preprocess.
TEST_F(ReconstructCli, Size512EndToEnd) {
  R3_REQUIRE_GOLDEN(preprocess, "preprocess");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const std::vector<std::string> files = {"aloeL.jpg", "gen_portrait.png"};  // aloeL first, as in 512c
  std::string list;
  for (auto& f : files) list += " " + q(preprocess + "/" + f);
  const fs::path out = tmp_ / "s512";
  // --focal: the Weiszfeld estimate of random weights is ~0 px, and PnP needs a focal.
  auto r = run(" --quiet --size 512 --min-conf 0 --focal 400 --dust3r " + q(dust3r) + " --regist3r " + q(regist3r) + " --output " +
               q(out.string()) + " --images" + list);
  ASSERT_EQ(r.status, 0) << r.output;
  const auto gold = SafetensorsFile::open(preprocess + "/expected.safetensors");
  const auto scene = SafetensorsFile::open((out / "scene.safetensors").string());
  const auto& first = gold.at("512c/" + files[0]);
  EXPECT_EQ(scene.at("pts3d").shape, (std::vector<int64_t>{2, first.shape[0], first.shape[1], 3}));
  EXPECT_EQ(scene.metadata.at("size"), "512");
  const auto ok = scene.at("pnp_ok").view<uint8_t>();
  int compared = 0;
  for (size_t i = 0; i < files.size(); ++i) {
    if (!ok[i]) continue;
    const std::string png = (out / "images" / (fs::path(files[i]).stem().string() + ".png")).string();
    const cv::Mat bgr = cv::imread(png, cv::IMREAD_COLOR);
    ASSERT_FALSE(bgr.empty()) << png;
    cv::Mat rgb;
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    const HostTensor& exp = gold.at("512c/" + files[i]);
    ASSERT_EQ(rgb.rows, exp.shape[0]);
    ASSERT_EQ(rgb.cols, exp.shape[1]);
    const auto e = exp.view<uint8_t>();
    size_t differing = 0;
    int worst = 0;
    for (size_t k = 0; k < e.size(); ++k) {
      const int d = std::abs(int(rgb.data[k]) - int(e[k]));
      differing += d != 0;
      worst = std::max(worst, d);
    }
    EXPECT_EQ(differing, 0u) << files[i] << ": up to " << worst << " levels off";
    ++compared;
  }
  EXPECT_GT(compared, 0) << "no image registered: images/ not written";
}

// Checkpoints the reconstruction cannot use are refused before any device
// work, by name: a Regist3R whose encoder does not match DUSt3R's, and output
// modes other than the public ones.
TEST_F(ReconstructCli, RefusesUnusableCheckpoints) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  const fs::path out = tmp_ / "out";
  auto expect_refused = [&](const std::string& models, const std::vector<std::string>& needles) {
    auto r = run(" --quiet --size 224" + models + " --output " + q(out.string()) + " --images" + tiny_images(images, 2));
    EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    for (auto& n : needles) EXPECT_NE(r.output.find(n), std::string::npos) << "expected '" << n << "' in: " << r.output;
    EXPECT_FALSE(fs::exists(out));
  };
  // A Regist3R with a 1x32 encoder against the golden DUSt3R's 4x96.
  const std::string small_regist3r = r3::test::write_tiny_pth(tmp_.string(), true, "linear");
  expect_refused(" --dust3r " + q(dust3r) + " --regist3r " + q(small_regist3r),
                 {"model sizes do not match", "DUSt3R encoder 4x96", "Regist3R encoder 1x32"});
  // Output modes: a depth mode and a confidence bound the official heads do not have.
  for (auto [from, to, needle] :
       {std::tuple<std::string, std::string, std::string>{"depth_mode=('exp', -inf, inf)", "depth_mode=('linear', -inf, inf)",
                                                          "depth_mode 'linear'"},
        std::tuple<std::string, std::string, std::string>{"conf_mode=('exp', 1, inf)", "conf_mode=('exp', 0, inf)",
                                                          "unsupported output mode bounds"}}) {
    std::string ctor = r3::test::tiny_constructor(false, "linear");
    ctor.replace(ctor.find(from), from.size(), to);
    const std::string path = (tmp_ / "odd_dust3r.pth").string();
    write_pth(path, ctor, r3::test::tiny_weights(ctor), 3);
    expect_refused(" --dust3r " + q(path), {needle});
  }
}

}  // namespace

namespace {

// Not a terminal (a log): per stage a "started" line, count lines at most one
// per second of the stage (and 5% apart), and the final line. Every image
// failing PnP (no pixel above the confidence threshold) is said once, with the
// likely cause and the flag to change, not once per image; the per-image
// reasons stay in the metadata.
TEST_F(ReconstructCli, ProgressInALogIsPlainAndRateLimited) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const auto out = tmp_ / "out";
  auto r = run(" --size 224 --batch 1 --min-conf 1e9 --dust3r " + q(dust3r) + " --regist3r " + q(regist3r) +
               " --output " + q(out.string()) + " --images " + q(images));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(r.output.find('\r'), std::string::npos);
  const auto lines = lines_of(r.output);
  for (const std::string& stage : kStages) {
    SCOPED_TRACE(stage);
    const std::string head = "[" + stage + "] ";
    std::vector<std::string> mine;
    for (const auto& l : lines)
      if (l.rfind(head, 0) == 0) mine.push_back(l.substr(head.size()));
    ASSERT_GE(mine.size(), 2u) << r.output;
    EXPECT_EQ(mine.front().rfind("started", 0), 0u) << mine.front();
    const std::string& last = mine.back();
    ASSERT_EQ(last.rfind("done", 0), 0u) << last;
    // "done in 0.12 s" or "done: 8 images in 1.5 s (5.33 images/s)"
    const size_t in = last.find(" in ");
    ASSERT_NE(in, std::string::npos) << last;
    const double seconds = std::stod(last.substr(in + 4));
    const size_t counts = mine.size() - 2;
    EXPECT_LE(double(counts), std::floor(seconds)) << "count lines closer than a second apart:\n" << r.output;
    if (stage == "load" || stage == "encode" || stage == "PnP") {
      EXPECT_EQ(last.rfind("done: 8 images", 0), 0u) << last;
    }
  }

  EXPECT_EQ(count_of(r.output, "PnP failed"), 1u) << r.output;
  EXPECT_NE(r.output.find("warning: PnP failed for all 8 images"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("likely cause: the confidence threshold min_conf 1e+09"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("(--min-conf)"), std::string::npos) << r.output;
  auto scene = SafetensorsFile::open((out / "scene.safetensors").string());
  const auto failed = nlohmann::json::parse(scene.metadata.at("pnp_failed"));
  ASSERT_EQ(failed.size(), 8u);
  EXPECT_NE(failed[0].at("reason").get<std::string>().find("only 0 points"), std::string::npos) << failed[0];
}

// On a terminal: one line per stage, redrawn with carriage returns, ended by a
// newline; the final frame of a counted stage shows the full count.
TEST_F(ReconstructCli, ProgressOnATerminalIsOneLinePerStage) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  auto r = run_on_terminal(" --size 224 --batch 1 --dust3r " + q(dust3r) + " --regist3r " + q(regist3r) +
                               " --output " + q((tmp_ / "out").string()) + " --images " + q(images),
                           100);
  ASSERT_TRUE(WIFEXITED(r.status) && WEXITSTATUS(r.status) == 0) << r.output;
  EXPECT_EQ(r.output.find("started"), std::string::npos) << r.output;
  const auto lines = lines_of(r.output);
  size_t at = 0;
  for (const std::string& stage : kStages) {
    SCOPED_TRACE(stage);
    // The stage's line: every frame starts with '\r' and names the stage.
    while (at < lines.size() && lines[at].find("\r[" + stage + "] ") != 0) ++at;
    ASSERT_LT(at, lines.size()) << "no line for the stage in:\n" << r.output;
    const std::string& line = lines[at];
    std::vector<std::string> frames;
    std::istringstream in(line.substr(1));
    for (std::string f; std::getline(in, f, '\r');) frames.push_back(f);
    ASSERT_GE(frames.size(), 2u) << line;  // drawn when the stage starts, redrawn when it ends
    for (const auto& f : frames) {
      EXPECT_EQ(f.rfind("[" + stage + "] ", 0), 0u) << f;
      EXPECT_LT(f.size(), 100u) << f;  // narrower than the terminal: no wrapped lines
    }
    if (stage == "load" || stage == "encode" || stage == "PnP") {
      EXPECT_NE(frames.front().find("  0% ["), std::string::npos) << frames.front();
      EXPECT_NE(frames.back().find("100% [####"), std::string::npos) << frames.back();
      EXPECT_NE(frames.back().find(" 8/8  "), std::string::npos) << frames.back();
      EXPECT_NE(frames.back().find("images/s"), std::string::npos) << frames.back();
    }
    ++at;
  }
  // The summary follows on its own lines.
  EXPECT_NE(r.output.find("\n8 images, root"), std::string::npos) << r.output;
}

// PNG header fields rewritten to claim another size (the CRC fixed).
std::vector<uint8_t> png_claiming(std::vector<uint8_t> png, uint32_t w, uint32_t h) {
  auto put = [&](size_t at, uint32_t v) {
    for (int k = 0; k < 4; ++k) png[at + size_t(k)] = uint8_t(v >> (24 - 8 * k));
  };
  put(16, w);
  put(20, h);
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 12; i < 29; ++i) {
    c ^= png[i];
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  put(29, ~c);
  return png;
}

void write_bytes(const fs::path& p, const std::vector<uint8_t>& b) {
  std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

// Bad images fail the run, all named in one error with the flag that skips
// them, nothing written; --skip-bad-images leaves them out and lists them.
// A file that is not an image is named once and not read.
TEST_F(ReconstructCli, BadImagesFailByNameOrAreSkipped) {
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const fs::path folder = tmp_ / "photos";
  fs::create_directories(folder);
  for (const char* name : {"left01.jpg", "left02.jpg", "left03.jpg"}) fs::copy_file(images + "/" + name, folder / name);
  std::ifstream jf(images + "/left04.jpg", std::ios::binary);
  const std::vector<uint8_t> jpeg((std::istreambuf_iterator<char>(jf)), {});
  write_bytes(folder / "truncated.jpg", {jpeg.begin(), jpeg.begin() + 5000});
  std::vector<uint8_t> png;
  ASSERT_TRUE(cv::imencode(".png", cv::imread(images + "/left05.jpg"), png));
  write_bytes(folder / "truncated.png", {png.begin(), png.begin() + std::ptrdiff_t(png.size() / 2)});
  std::vector<uint8_t> corrupt = png;
  corrupt[corrupt.size() / 2] ^= 0x10;
  write_bytes(folder / "corrupt.png", corrupt);
  write_bytes(folder / "huge.png", png_claiming(png, 20000, 20000));
  { std::ofstream(folder / "text.jpg") << "not a picture"; }
  { std::ofstream(folder / "notes.txt") << "taken with a phone"; }
  const std::vector<std::pair<std::string, std::string>> bad = {{"corrupt.png", "CRC error"},
                                                                {"huge.png", "20000x20000 pixels"},
                                                                {"text.jpg", "not a JPEG"},
                                                                {"truncated.jpg", "image file is truncated"},
                                                                {"truncated.png", "image file is truncated"}};
  const std::string common = " --size 224 --dust3r " + q(dust3r) + " --regist3r " + q(regist3r);
  const auto out = tmp_ / "out";

  auto r = run(" --quiet" + common + " --output " + q(out.string()) + " --images " + q(folder.string()));
  EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
  const auto lines = lines_of(r.output);
  ASSERT_EQ(lines.size(), 2u) << r.output;  // the note about notes.txt, the error
  EXPECT_NE(lines[0].find("notes.txt"), std::string::npos) << lines[0];
  EXPECT_NE(lines[0].find("not an image"), std::string::npos) << lines[0];
  EXPECT_NE(lines[1].find("5 of 8 images cannot be used"), std::string::npos) << lines[1];
  for (const auto& [name, why] : bad) {
    EXPECT_NE(lines[1].find((folder / name).string() + ": "), std::string::npos) << name << " in " << lines[1];
    EXPECT_NE(lines[1].find(why), std::string::npos) << why << " in " << lines[1];
  }
  EXPECT_NE(lines[1].find("(pass --skip-bad-images to leave them out)"), std::string::npos) << lines[1];
  EXPECT_EQ(lines[1].find("notes.txt"), std::string::npos) << lines[1];
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));

  // One bad file given by name fails the same way.
  r = run(" --quiet" + common + " --output " + q(out.string()) + " --images " + q((folder / "left01.jpg").string()) +
          " " + q((folder / "truncated.jpg").string()));
  EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
  EXPECT_NE(r.output.find("truncated.jpg: image file is truncated"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));

  r = run(" --quiet --skip-bad-images" + common + " --output " + q(out.string()) + " --images " + q(folder.string()));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(count_of(r.output, "left out 5 of 8 images"), 1u) << r.output;
  auto scene = SafetensorsFile::open((out / "scene.safetensors").string());
  EXPECT_EQ(nlohmann::json::parse(scene.metadata.at("images")),
            nlohmann::json::parse(R"(["left01.jpg", "left02.jpg", "left03.jpg"])"));
  EXPECT_EQ(scene.at("pts3d").shape[0], 3);
  EXPECT_EQ(scene.metadata.at("skip_bad_images"), "true");
  const auto skipped = nlohmann::json::parse(scene.metadata.at("skipped_images"));
  ASSERT_EQ(skipped.size(), bad.size()) << skipped;
  for (size_t i = 0; i < bad.size(); ++i) {
    EXPECT_EQ(skipped[i].at("name"), bad[i].first);
    EXPECT_NE(skipped[i].at("reason").get<std::string>().find(bad[i].second), std::string::npos) << skipped[i];
  }

  // Nothing usable: an error even when skipping, and no output.
  const auto out2 = tmp_ / "out2";
  r = run(" --quiet --skip-bad-images" + common + " --output " + q(out2.string()) + " --images " +
          q((folder / "truncated.jpg").string()) + " " + q((folder / "text.jpg").string()));
  EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
  EXPECT_NE(r.output.find("no usable images"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out2));
  EXPECT_FALSE(fs::exists(out2.string() + ".partial"));
}

}  // namespace
