// `regist3r reconstruct`'s outputs through the binary: scene.glb and
// transforms.json read back against points.ply and cameras.json of the same run,
// and --export (only the listed outputs are written; bad names refused by value).
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "model/checkpoint/safetensors.h"
#include "pipeline/export/export_cameras_json.h"
#include "pipeline/export/export_ply.h"
#include "pipeline/reconstruction_output.h"
#include "tests/support/cli_run.h"
#include "tests/support/golden.h"
#include "tests/support/scene_files.h"

namespace fs = std::filesystem;
using namespace r3;

namespace {

std::string q(const std::string& s) { return "'" + s + "'"; }

using r3::test::RunResult;
RunResult run(const std::string& args, const std::string& env = "") { return r3::test::run_reconstruct(args, env); }

// The files and folders directly in `dir`.
std::set<std::string> entries(const fs::path& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.insert(e.path().filename().string());
  return out;
}

class ExportCli : public r3::test::ScratchDirTest {
 protected:
  ExportCli() : ScratchDirTest("r3_export_cli_") {}
};

// The golden tiny case's first `n_images` images and its checkpoints as
// reconstruct arguments (the test skips, or fails under CI, without them). The
// tiny random networks give a focal estimate near 0 and confidences below the
// default threshold, so a focal and --min-conf 0 are given: every image is
// registered and every pixel exported.
#define R3_TINY_ARGS(var, n_images)                                                                           \
  R3_REQUIRE_GOLDEN(images_dir_, "pipeline_tiny");                                                            \
  R3_REQUIRE_GOLDEN(dust3r_, "dust3r_tiny/model.pth");                                                        \
  R3_REQUIRE_GOLDEN(regist3r_, "regist3r_tiny/model.pth");                                                    \
  std::string var = " --quiet --size 224 --focal 224 --min-conf 0 --dust3r " + q(dust3r_) + " --regist3r " +     \
                    q(regist3r_) + " --images";                                                               \
  {                                                                                                           \
    const char* names[] = {"left01.jpg", "left02.jpg", "left03.jpg", "left04.jpg", "left05.jpg", "left06.jpg"}; \
    for (int i = 0; i < (n_images); ++i) var += " " + q(images_dir_ + "/" + names[i]);                         \
  }

TEST_F(ExportCli, GlbAndTransformsMatchPlyAndCamerasJson) {
  R3_TINY_ARGS(args, 3);
  const fs::path out = tmp_ / "all";
  auto r = run(args + " --output " + q(out.string()));
  ASSERT_EQ(r.status, 0) << r.output;
  for (const char* f : {"scene.safetensors", "points.ply", "cameras.json", "sparse", "images", "scene.glb",
                        "transforms.json", "viewer.html"})
    EXPECT_TRUE(fs::exists(out / f)) << f;

  // Registered images in input order: cameras.json's entries, named by the
  // processed image; the GLB's camera nodes are named by the input image.
  const auto scene = SafetensorsFile::open((out / "scene.safetensors").string());
  const auto input_names = nlohmann::json::parse(scene.metadata.at("images"));
  const auto pnp_ok = scene.at("pnp_ok").view<uint8_t>();
  const auto cameras = read_cameras_json((out / "cameras.json").string());
  std::vector<RegisteredImage> by_input_name;
  for (size_t i = 0, k = 0; i < input_names.size(); ++i) {
    if (!pnp_ok[i]) continue;
    ASSERT_LT(k, cameras.size());
    by_input_name.push_back(cameras[k++]);
    by_input_name.back().name = input_names[i].get<std::string>();
  }
  ASSERT_EQ(by_input_name.size(), cameras.size());
  ASSERT_FALSE(cameras.empty());
  const PointCloud cloud = read_ply((out / "points.ply").string());
  ASSERT_GT(cloud.size(), 0u);
  r3::test::expect_glb_matches((out / "scene.glb").string(), cloud, by_input_name);
  r3::test::expect_gltf_valid((out / "scene.glb").string());

  r3::test::expect_transforms_match((out / "transforms.json").string(), cameras, "points.ply");
  // Every frame's image is there, at the resolution its intrinsics refer to.
  std::ifstream f(out / "transforms.json");
  const auto transforms = nlohmann::json::parse(f);
  for (const auto& frame : transforms.at("frames")) {
    const cv::Mat im = cv::imread((out / frame.at("file_path").get<std::string>()).string());
    ASSERT_FALSE(im.empty()) << frame.at("file_path");
    EXPECT_EQ(im.cols, transforms.at("w").get<int>());
    EXPECT_EQ(im.rows, transforms.at("h").get<int>());
  }
  std::printf("[  SIZES   ] points.ply %ju B, scene.glb %ju B, transforms.json %ju B, viewer.html %ju B (%zu points)\n",
              uintmax_t(fs::file_size(out / "points.ply")), uintmax_t(fs::file_size(out / "scene.glb")),
              uintmax_t(fs::file_size(out / "transforms.json")), uintmax_t(fs::file_size(out / "viewer.html")),
              cloud.size());
}

TEST_F(ExportCli, OnlyTheListedOutputsAreWritten) {
  R3_TINY_ARGS(args, 1);
  auto written = [&](const std::string& name, const std::string& list, const std::string& env = "") {
    const fs::path out = tmp_ / name;
    auto r = run(args + " --export " + list + " --output " + q(out.string()), env);
    EXPECT_EQ(r.status, 0) << list << ": " << r.output;
    return r.status == 0 ? entries(out) : std::set<std::string>{};
  };
  EXPECT_EQ(written("ply_json", "ply,json"), (std::set<std::string>{"scene.safetensors", "points.ply", "cameras.json"}));
  // transforms.json refers to images/, which comes with it; without the PLY it names none.
  EXPECT_EQ(written("glb_transforms", "transforms,glb"),
            (std::set<std::string>{"scene.safetensors", "scene.glb", "transforms.json", "images"}));
  {
    std::ifstream f(tmp_ / "glb_transforms" / "transforms.json");
    EXPECT_FALSE(nlohmann::json::parse(f).contains("ply_file_path"));
  }
  EXPECT_EQ(written("colmap_viewer", "viewer,colmap"),
            (std::set<std::string>{"scene.safetensors", "sparse", "images", "viewer.html"}));
}

TEST_F(ExportCli, BadExportListsAreRefusedByValue) {
  R3_TINY_ARGS(args, 1);
  const std::string out = (tmp_ / "out").string();
  auto expect_error = [&](const std::string& extra, const std::vector<std::string>& needles,
                          const std::string& env = "") {
    auto r = run(args + extra + " --output " + q(out), env);
    EXPECT_EQ(WEXITSTATUS(r.status), 1) << extra << ": " << r.output;
    for (const auto& n : needles) EXPECT_NE(r.output.find(n), std::string::npos) << "'" << n << "' not in: " << r.output;
    EXPECT_FALSE(fs::exists(out)) << extra;
    EXPECT_FALSE(fs::exists(out + ".partial")) << extra;
  };
  expect_error(" --export ply,mesh", {"--export", "'mesh'", "ply, colmap, json, glb, transforms, viewer"});
  expect_error(" --export ''", {"--export", "''"});
  expect_error(" --export ply,", {"--export", "''"});
  // Asked for, a viewer without three.js fails before any work, naming the file.
  expect_error(" --export viewer", {"--export", "/nonexistent/three.min.js", "libjs-three"},
               "REGIST3R_THREE_JS_DIR=/nonexistent ");
}

// By default a missing three.js leaves the viewer out with a warning; the rest is written.
TEST_F(ExportCli, DefaultExportsWithoutThreeJsSkipTheViewer) {
  R3_TINY_ARGS(args, 1);
  const fs::path out = tmp_ / "out";
  auto r = run(args + " --output " + q(out.string()), "REGIST3R_THREE_JS_DIR=/nonexistent ");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("warning: no viewer.html: it needs /nonexistent/three.min.js"), std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(out / "viewer.html"));
  EXPECT_TRUE(fs::exists(out / "scene.glb"));
  EXPECT_TRUE(fs::exists(out / "transforms.json"));
}

// The library's side: the export list parses by name and its errors name the
// setting and the value, never a flag.
TEST(OutputFormats, ParseAndCheckNameTheSetting) {
  EXPECT_EQ(parse_output_formats("all"), all_output_formats());
  EXPECT_EQ(parse_output_formats("viewer,ply"), (std::set<OutputFormat>{OutputFormat::Ply, OutputFormat::Viewer}));
  EXPECT_EQ(all_output_formats().size(), 6u);
  for (OutputFormat f : all_output_formats()) EXPECT_EQ(parse_output_formats(output_format_name(f)), std::set{f});
  auto expect_invalid = [](const std::function<void()>& f, const std::string& needle) {
    try {
      f();
      ADD_FAILURE() << "no error; expected " << needle;
    } catch (const InvalidSetting& e) {
      EXPECT_EQ(e.setting(), "exports");
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      EXPECT_EQ(std::string(e.what()).find("--"), std::string::npos) << "the library names no flags: " << e.what();
    }
  };
  expect_invalid([] { parse_output_formats("ply,PLY"); }, "'PLY'");
  expect_invalid([] { parse_output_formats(""); }, "''");
  OutputOptions o;
  o.three_js_dir = "/nonexistent";
  expect_invalid([&] { o.check(); }, "/nonexistent/three.min.js");
  // A default list drops the viewer instead, saying why; then the check passes.
  EXPECT_NE(o.skip_viewer_without_three_js().find("/nonexistent/three.min.js"), std::string::npos);
  EXPECT_EQ(o.exports.count(OutputFormat::Viewer), 0u);
  EXPECT_NO_THROW(o.check());
  EXPECT_EQ(o.skip_viewer_without_three_js(), "");
  o.exports = {OutputFormat::Ply};
  EXPECT_NO_THROW(o.check());
}

TEST_F(ExportCli, UsageNamesTheOutputs) {
  auto r = run(" --help");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("--export LIST"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("scene.safetensors is always written"), std::string::npos) << r.output;
}

}  // namespace
