// `reconstruct --resume` (pipeline/run/partial_run.h): a run killed with
// SIGKILL at several points and resumed writes exactly, byte for byte, the
// output of an uninterrupted run; a partial run whose images, checkpoints or
// settings changed is refused with the difference named; a run that is not
// resumed does not silently discard an interrupted one.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <string>
#include <thread>
#include <vector>

#include "pipeline/run/image_result_store.h"
#include "pipeline/run/partial_run.h"
#include "tests/support/cli_run.h"
#include "tests/support/golden.h"

namespace {

namespace fs = std::filesystem;
using r3::test::RunResult;

std::string q(const std::string& s) { return "'" + s + "'"; }

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Every file under `dir`, by relative path.
std::vector<std::string> files_under(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out.push_back(fs::relative(e.path(), dir).string());
  std::sort(out.begin(), out.end());
  return out;
}

// Complete records of `field` in a result store being written by another
// process; 0 while it is not there yet (or not yet a whole store).
int complete_records(const fs::path& store, const std::string& field, int images, const std::vector<r3::StoreField>& fields) {
  std::error_code ec;
  if (!fs::exists(store, ec)) return 0;
  try {
    auto s = r3::ImageResultStore::open(store.string(), images, fields);
    const int f = s.field(field);
    int n = 0;
    for (int i = 0; i < images; ++i) n += s.state(f, i) == r3::RecordState::Complete;
    return n;
  } catch (const std::exception&) {
    return 0;
  }
}

class ResumeCli : public r3::test::ScratchDirTest {
 protected:
  ResumeCli() : ScratchDirTest("r3_resume_") {}

  void SetUp() override {
    ScratchDirTest::SetUp();
    images_ = r3::test::golden_path("pipeline_tiny");
    dust3r_ = r3::test::golden_path("dust3r_tiny/model.pth");
    regist3r_ = r3::test::golden_path("pipeline_shared_encoder/regist3r.pth");
    if (images_.empty()) return;
    // Copies of the images: the tests change one of them.
    fs::create_directories(tmp_ / "images");
    for (const auto& e : fs::directory_iterator(images_))
      if (e.path().extension() == ".jpg") fs::copy_file(e.path(), tmp_ / "images" / e.path().filename());
  }
  bool have_data() const { return !images_.empty() && !dust3r_.empty() && !regist3r_.empty(); }

  // The reconstruct arguments for the 8 tiny images into `out` (batch 1: many
  // small steps, so the kill points below are met one at a time), with the
  // Regist3R checkpoint whose target encoder is DUSt3R's (features reused and
  // released), or with `regist3r` instead.
  std::string args(const fs::path& out, const std::string& extra = "", const std::string& regist3r = "") const {
    return "--quiet --size 224 --weights f32 --batch 1 --min-conf 1.2 --dust3r " + q(dust3r_) + " --regist3r " +
           q(regist3r.empty() ? regist3r_ : regist3r) + " --output " + q(out.string()) + extra + " --images " +
           q((tmp_ / "images").string());
  }

  // Starts `regist3r reconstruct ARGS` and kills it with SIGKILL as soon as
  // `ready` holds; returns false when the run ended first.
  bool kill_when(const std::string& arguments, const std::function<bool()>& ready, std::string* log_text) {
    const fs::path log = tmp_ / "killed.log";
    const std::string cmd = "exec env " + r3::test::regist3r_command() + " reconstruct " + arguments + " > " +
                            q(log.string()) + " 2>&1";
    const pid_t pid = ::fork();
    if (pid == 0) {
      ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
    bool killed = false;
    for (;;) {
      int status = 0;
      if (::waitpid(pid, &status, WNOHANG) == pid) break;  // ended on its own
      if (ready()) {
        ::kill(pid, SIGKILL);
        ::waitpid(pid, &status, 0);
        killed = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::microseconds(500));
    }
    *log_text = file_bytes(log);
    return killed;
  }

  // The store layout of this case (8 images, 224x224, the tiny encoder's 196 tokens x 96 channels).
  std::vector<r3::StoreField> fields() const {
    const int64_t pixels = 224 * 224;
    return {{"features", 196 * kEncoderWidth}, {"pts3d", pixels * 3}, {"conf", pixels}, {"conf_in", pixels}};
  }
  static constexpr int kImages = 8;
  static constexpr int64_t kEncoderWidth = 96;

  std::string images_, dust3r_, regist3r_;
};

#define R3_REQUIRE_RESUME_DATA()                                                            \
  do {                                                                                      \
    R3_REQUIRE_GOLDEN(images_check, "pipeline_tiny");                                       \
    R3_REQUIRE_GOLDEN(dust3r_check, "dust3r_tiny/model.pth");                               \
    R3_REQUIRE_GOLDEN(regist3r_check, "pipeline_shared_encoder/regist3r.pth");              \
  } while (0)

TEST_F(ResumeCli, KilledAtSeveralPointsAndResumedGivesTheUninterruptedOutput) {
  R3_REQUIRE_RESUME_DATA();
  const fs::path reference = tmp_ / "reference";
  const RunResult whole = r3::test::run_reconstruct(args(reference));
  ASSERT_EQ(whole.status, 0) << whole.output;
  const std::vector<std::string> reference_files = files_under(reference);
  ASSERT_GE(reference_files.size(), 5u);

  const fs::path out = tmp_ / "scene";
  const fs::path partial = out.string() + ".partial";
  const fs::path store = partial / r3::kResultStoreFile;
  auto registered = [&] { return complete_records(store, "pts3d", kImages, fields()); };
  struct KillPoint {
    std::string name;
    std::function<bool()> ready;
  };
  // Each point a fresh run is killed at, then resumed (and the first resume is
  // itself killed at a later point before the last one finishes).
  const std::vector<std::vector<KillPoint>> schedules = {
      {{"while encoding (3 images' features stored)", [&] { return complete_records(store, "features", kImages, fields()) >= 3; }},
       {"after the root and 2 registrations", [&] { return registered() >= 3; }}},
      {{"after the affinity was kept", [&] { return fs::exists(partial / r3::kAffinityFile); }}},
      {{"after 6 of 8 pointmaps", [&] { return registered() >= 6; }}},
      {{"while exporting (scene.safetensors started)", [&] { return fs::exists(partial / "scene.safetensors"); }}},
  };
  for (const auto& schedule : schedules) {
    fs::remove_all(out);
    fs::remove_all(partial);
    for (size_t k = 0; k < schedule.size(); ++k) {
      std::string log;
      const bool killed = kill_when(args(out, k == 0 ? "" : " --resume"), schedule[k].ready, &log);
      ASSERT_TRUE(killed) << "the run ended before the kill point '" << schedule[k].name << "':\n" << log;
      ASSERT_FALSE(fs::exists(out)) << schedule[k].name;                     // nothing looks complete
      ASSERT_TRUE(fs::is_directory(partial)) << schedule[k].name;
    }
    const RunResult resumed = r3::test::run_reconstruct(args(out, " --resume"));
    ASSERT_EQ(resumed.status, 0) << schedule.back().name << ":\n" << resumed.output;
    EXPECT_FALSE(fs::exists(partial)) << schedule.back().name;
    ASSERT_EQ(files_under(out), reference_files) << schedule.back().name;  // no run-state file left in DIR
    for (const auto& f : reference_files)
      EXPECT_TRUE(file_bytes(out / f) == file_bytes(reference / f)) << f << " differs after a kill "
                                                                     << schedule.back().name;
  }
}

// Regist3R's own target encoder (not DUSt3R's): the resumed run encodes only
// what it registers, and the scene still records every image's encoding.
TEST_F(ResumeCli, OwnTargetEncoderResumesToTheSameBytes) {
  R3_REQUIRE_RESUME_DATA();
  const std::string own = r3::test::golden_path("regist3r_tiny/model.pth");
  ASSERT_FALSE(own.empty());
  const fs::path reference = tmp_ / "reference", out = tmp_ / "scene";
  const fs::path partial = out.string() + ".partial";
  ASSERT_EQ(r3::test::run_reconstruct(args(reference, "", own)).status, 0);
  std::string log;
  ASSERT_TRUE(kill_when(args(out, "", own),
                        [&] { return complete_records(partial / r3::kResultStoreFile, "pts3d", kImages, fields()) >= 4; },
                        &log))
      << log;
  const RunResult resumed = r3::test::run_reconstruct(args(out, " --resume", own));
  ASSERT_EQ(resumed.status, 0) << resumed.output;
  ASSERT_EQ(files_under(out), files_under(reference));
  for (const auto& f : files_under(reference))
    EXPECT_TRUE(file_bytes(out / f) == file_bytes(reference / f)) << f << " differs";
}

// The batch size is not bound by the manifest (it does not change the numbers):
// a run killed at batch 1 (say it ran out of device memory) and resumed with
// --batch 3 writes what an uninterrupted run with --batch 3 writes.
TEST_F(ResumeCli, ResumedWithAnotherBatchGivesThatBatchsOutput) {
  R3_REQUIRE_RESUME_DATA();
  const fs::path reference = tmp_ / "reference", out = tmp_ / "scene";
  const fs::path partial = out.string() + ".partial";
  ASSERT_EQ(r3::test::run_reconstruct(args(reference, " --batch 3")).status, 0);
  std::string log;
  ASSERT_TRUE(kill_when(args(out),
                        [&] { return complete_records(partial / r3::kResultStoreFile, "pts3d", kImages, fields()) >= 3; },
                        &log))
      << log;
  const RunResult resumed = r3::test::run_reconstruct(args(out, " --resume --batch 3"));
  ASSERT_EQ(resumed.status, 0) << resumed.output;
  ASSERT_EQ(files_under(out), files_under(reference));
  for (const auto& f : files_under(reference))
    EXPECT_TRUE(file_bytes(out / f) == file_bytes(reference / f)) << f << " differs";
}

TEST_F(ResumeCli, ChangedInputsAreRefusedByName) {
  R3_REQUIRE_RESUME_DATA();
  const fs::path out = tmp_ / "scene";
  const fs::path partial = out.string() + ".partial";
  std::string log;
  ASSERT_TRUE(kill_when(args(out), [&] { return fs::exists(partial / r3::kAffinityFile); }, &log)) << log;
  const std::string manifest_before = file_bytes(partial / r3::kRunManifestFile);

  // Without --resume the interrupted run is not thrown away.
  RunResult r = r3::test::run_reconstruct(args(out));
  EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
  EXPECT_NE(r.output.find("holds an interrupted run: continue it with --resume"), std::string::npos) << r.output;
  // Another setting.
  r = r3::test::run_reconstruct(args(out, " --resume --tree spt"));
  EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
  EXPECT_NE(r.output.find("setting tree: MST in the partial run, SPT now"), std::string::npos) << r.output;
  // Another checkpoint for the same role.
  const std::string other_regist3r = r3::test::golden_path("regist3r_tiny/model.pth");
  ASSERT_FALSE(other_regist3r.empty());
  std::string changed = args(out, " --resume");
  changed.replace(changed.find(regist3r_), regist3r_.size(), other_regist3r);
  r = r3::test::run_reconstruct(changed);
  EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
  EXPECT_NE(r.output.find("checkpoint regist3r: another file (" + regist3r_ + ", " +
                          std::to_string(fs::file_size(regist3r_)) + " bytes in the partial run; " + other_regist3r +
                          ", " + std::to_string(fs::file_size(other_regist3r)) + " bytes now)"),
            std::string::npos)
      << r.output;
  // An image whose contents changed (same name, same size).
  {
    std::string bytes = file_bytes(tmp_ / "images" / "left03.jpg");
    bytes[bytes.size() / 2] ^= 0x20;
    std::ofstream(tmp_ / "images" / "left03.jpg", std::ios::binary) << bytes;
  }
  r = r3::test::run_reconstruct(args(out, " --resume"));
  EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
  EXPECT_NE(r.output.find("left03.jpg"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("contents changed"), std::string::npos) << r.output;
  // Nothing of the partial run was touched by the refusals.
  EXPECT_EQ(file_bytes(partial / r3::kRunManifestFile), manifest_before);
  EXPECT_FALSE(fs::exists(out));
  // --overwrite discards it and starts afresh.
  r = r3::test::run_reconstruct(args(out, " --overwrite"));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_FALSE(fs::exists(partial));
  EXPECT_TRUE(fs::exists(out / "scene.safetensors"));
}

TEST_F(ResumeCli, NothingToResumeAndContradictoryFlagsAreErrors) {
  R3_REQUIRE_RESUME_DATA();
  const fs::path out = tmp_ / "scene";
  RunResult r = r3::test::run_reconstruct(args(out, " --resume"));
  EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
  EXPECT_NE(r.output.find("nothing to resume: " + fs::absolute(out).string() + ".partial does not exist"),
            std::string::npos)
      << r.output;
  r = r3::test::run_reconstruct(args(out, " --resume --overwrite"));
  EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
  EXPECT_NE(r.output.find("give one of them"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
}

TEST_F(ResumeCli, AnOutputFolderThatCannotBeMadeIsNamed) {
  R3_REQUIRE_RESUME_DATA();
  // /proc takes no new folders, whoever runs the test (root included).
  const RunResult r = r3::test::run_reconstruct(args("/proc/r3_scene"));
  EXPECT_EQ(WEXITSTATUS(r.status), 1) << r.output;
  EXPECT_NE(r.output.find("/proc/r3_scene.partial: cannot be created"), std::string::npos) << r.output;
}

}  // namespace
