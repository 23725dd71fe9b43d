// `regist3r reconstruct` with keyframes and with an ensemble, on the tiny
// golden checkpoints and 6 of the images of pipeline_tiny at 224: three keyframes
// and an ensemble of 3 run and say so in the scene file and the stage table;
// bad options are refused by flag before any network work. (The bit-for-bit
// checks against the plain run are in test_large_scene_golden, in-process.)
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "model/checkpoint/safetensors.h"
#include "tests/support/cli_run.h"

namespace fs = std::filesystem;
using r3::test::run_reconstruct;

namespace {

std::string quote(const std::string& s) { return "'" + s + "'"; }

class LargeSceneCli : public r3::test::ScratchDirTest {
 protected:
  LargeSceneCli() : ScratchDirTest("r3_large_scene_cli_") {}

  // The reconstruct command line for the tiny case, writing into tmp_/out.
  // `lively`: the pipeline_lively networks, whose pointmaps keep their spread
  // at every depth, so that PnP finds poses (with --min-conf 0 and a focal).
  bool args(const std::string& out, const std::string& extra, std::string& line, bool lively = false) {
    dir_ = r3::test::golden_path("pipeline_tiny");
    const auto dust3r = r3::test::golden_path(lively ? "pipeline_lively/dust3r.pth" : "dust3r_tiny/model.pth");
    const auto regist3r = r3::test::golden_path(lively ? "pipeline_lively/regist3r.pth" : "regist3r_tiny/model.pth");
    if (dir_.empty() || dust3r.empty() || regist3r.empty()) return false;
    line = "--size 224 --dust3r " + quote(dust3r) + " --regist3r " + quote(regist3r) + " --output " +
           quote((tmp_ / out).string()) + " --export json " + extra + " --images";
    auto info = nlohmann::json::parse(std::ifstream(dir_ + "/case.json"));
    int count = 0;  // 6 images: enough for three trees; the networks on lavapipe are the test's time
    for (auto& name : info["images"])
      if (count++ < 6) line += " " + quote(dir_ + "/" + name.get<std::string>());
    return true;
  }
  r3::SafetensorsFile scene(const std::string& out) {
    return r3::SafetensorsFile::open((tmp_ / out / "scene.safetensors").string());
  }
  std::string dir_;
};

#define R3_TINY_ARGS(line, out, extra, ...)                                              \
  std::string line;                                                                      \
  if (!args(out, extra, line, ##__VA_ARGS__)) {                                          \
    if (r3::test::in_ci()) FAIL() << "golden data missing under CI";                     \
    GTEST_SKIP() << "golden data not found under " << r3::test::golden_dir();            \
  }

}  // namespace

TEST_F(LargeSceneCli, ForestFromThreeKeyframes) {
  R3_TINY_ARGS(three, "three", "--keyframes 3 --compress 1");
  auto r = run_reconstruct(three);
  ASSERT_EQ(r.status, 0) << r.output;
  // The stage table lists building the forest and the keyframe tree.
  EXPECT_NE(r.output.find("\nforest "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\nkeyframe tree "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("3 keyframes (keyframe tree)"), std::string::npos) << r.output;
  auto s = scene("three");
  auto keyframe = s.at("keyframe").view<uint8_t>();
  auto tree_root = s.at("tree_root").view<int32_t>();
  auto parent = s.at("parent").view<int32_t>();
  // Keyframes of 6 images: positions 1, 3, 5.
  const std::vector<int> expected{1, 3, 5};
  for (int i = 0; i < 6; ++i) {
    const bool is_kf = std::find(expected.begin(), expected.end(), i) != expected.end();
    EXPECT_EQ(keyframe[size_t(i)], is_kf ? 1 : 0) << i;
    EXPECT_EQ(parent[size_t(i)] == -1, is_kf) << i;
    if (!is_kf) {
      EXPECT_TRUE(std::find(expected.begin(), expected.end(), tree_root[size_t(i)]) != expected.end()) << i;
      EXPECT_EQ(tree_root[size_t(i)], parent[size_t(i)] >= 0 && keyframe[size_t(parent[size_t(i)])]
                                          ? parent[size_t(i)]
                                          : tree_root[size_t(parent[size_t(i)])])
          << i;
    }
  }
  EXPECT_EQ(s.metadata.at("keyframe_source"), "keyframe tree");
  const auto pts = s.at("pts3d").to_float();
  for (float v : pts) ASSERT_TRUE(std::isfinite(v));
}

TEST_F(LargeSceneCli, EnsembleOfThree) {
  R3_TINY_ARGS(three, "ens", "--ensemble 3 --ensemble-seed 5 --min-conf 0 --focal 100", true);
  auto r = run_reconstruct(three);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("\nensemble roots "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\nensemble "), std::string::npos) << r.output;
  auto s = scene("ens");
  EXPECT_EQ(s.at("ensemble_depth").shape, (std::vector<int64_t>{3, 6}));
  auto keyframe = s.at("keyframe").view<uint8_t>();
  EXPECT_EQ(std::count(keyframe.begin(), keyframe.end(), 1), 3);
  EXPECT_EQ(nlohmann::json::parse(s.metadata.at("ensemble_roots")).size(), 3u);
  EXPECT_EQ(s.metadata.at("ensemble_seed"), "5");
  EXPECT_GE(std::stod(s.metadata.at("ensemble_initial_objective")), std::stod(s.metadata.at("ensemble_objective")));
  EXPECT_EQ(s.metadata.at("ensemble_runs_used"), "[true,true,true]");
  auto ok = s.at("pnp_ok").view<uint8_t>();
  EXPECT_EQ(std::count(ok.begin(), ok.end(), 1), 6) << "every image posed in some run";
  // Each pointmap comes from a run where its image is shallowest.
  auto run = s.at("ensemble_run").view<int32_t>();
  auto depth = s.at("ensemble_depth").view<int32_t>();
  for (size_t i = 0; i < 6; ++i)
    for (size_t k = 0; k < 3; ++k) EXPECT_LE(depth[size_t(run[i]) * 6 + i], depth[k * 6 + i]) << i;
}

TEST_F(LargeSceneCli, BadOptionsAreRefusedByFlag) {
  struct Bad {
    std::string extra, flag, words;
  };
  std::ofstream(tmp_ / "list.txt") << "left01.jpg\nnot_an_input.jpg\n";
  std::ofstream(tmp_ / "dups.txt") << "left01.jpg\nleft01.jpg\n";
  const std::vector<Bad> cases = {
      {"--keyframes 0", "--keyframes", "must be >= 1"},
      {"--keyframes 9", "--keyframes", "between 1 and the 6 images"},
      {"--keyframe-list " + quote((tmp_ / "list.txt").string()), "--keyframe-list", "not_an_input.jpg"},
      {"--keyframe-list " + quote((tmp_ / "dups.txt").string()), "--keyframe-list", "already a keyframe"},
      {"--keyframes 2 --keyframe-pointmaps " + quote((tmp_ / "none.safetensors").string()), "--keyframe-pointmaps",
       "none.safetensors"},
      {"--keyframe-pointmaps x.safetensors", "--keyframe-pointmaps", "need keyframes"},
      {"--ensemble 0", "--ensemble", "must be >= 1"},
      {"--ensemble 9", "--ensemble", "between 1 and the 6 images"},
      {"--ensemble 2 --keyframes 2", "--ensemble", "cannot be combined"},
  };
  for (const auto& c : cases) {
    R3_TINY_ARGS(line, "bad", c.extra);
    const auto r = run_reconstruct(line);
    EXPECT_NE(r.status, 0) << c.extra;
    EXPECT_NE(r.output.find(c.flag), std::string::npos) << c.extra << ":\n" << r.output;
    EXPECT_NE(r.output.find(c.words), std::string::npos) << c.extra << ":\n" << r.output;
    EXPECT_EQ(r.output.find("[encode]"), std::string::npos) << "refused after network work: " << c.extra;
    EXPECT_FALSE(fs::exists(tmp_ / "bad"));
  }
}
