// The pipeline after the network (focal, PnP, exports) on a synthetic scene
// with known cameras, the network replaced by an oracle that returns the exact
// world pointmaps (world = the root camera's frame, as the network predicts).
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "model/checkpoint/safetensors.h"
#include "pipeline/evaluation/colmap_reader.h"
#include "pipeline/evaluation/pointcloud_metrics.h"
#include "pipeline/evaluation/pose_metrics.h"
#include "pipeline/evaluation/synthetic_scene.h"
#include "pipeline/export/export_cameras_json.h"
#include "pipeline/reconstruction.h"
#include "pipeline/reconstruction_output.h"
#include "tests/support/golden.h"
#include "tests/support/oracle_scene.h"

namespace fs = std::filesystem;
using namespace r3;
using r3::test::make_oracle_scene;

namespace {

TEST(PipelineOracle, RecoversKnownCamerasAndFocal) {
  auto s = make_oracle_scene(6, 160, 120, 140.0);
  Progress progress(/*quiet=*/true);
  ReconstructionOptions opt;
  estimate_cameras(s.rec, opt, progress);
  EXPECT_NEAR(s.rec.focal_px, s.focal, 0.01 * s.focal);
  std::vector<Rigid3d> pred;
  for (auto& p : s.rec.poses) {
    ASSERT_TRUE(p.ok) << p.reason;
    pred.push_back(p.cam_from_world);
  }
  // Compare after the similarity alignment of the camera centres the evaluation uses.
  auto sim = align_camera_centers(pred, s.gt_cam_from_world);
  for (size_t i = 0; i < pred.size(); ++i) {
    Eigen::Vector3d c_pred = sim * camera_center(pred[i]);
    Eigen::Vector3d c_gt = camera_center(s.gt_cam_from_world[i]);
    EXPECT_LT((c_pred - c_gt).norm(), 0.01 * s.extent) << "camera " << i;
    Eigen::Matrix3d R_pred = pred[i].rotation * sim.rotation.transpose();  // cam_from_gtworld
    EXPECT_LT(rotation_angle_deg(R_pred, s.gt_cam_from_world[i].rotation), 0.1) << "camera " << i;
  }
  auto metrics = relative_pose_errors(pred, s.gt_cam_from_world);
  EXPECT_DOUBLE_EQ(relative_rotation_accuracy(metrics, 1.0), 1.0);
}

TEST(PipelineOracle, WrongFocalGivenByUserDegradesPoses) {
  // The test above would pass with any focal if PnP ignored it: a 30% wrong
  // focal must move the cameras.
  auto s = make_oracle_scene(6, 160, 120, 140.0);
  Progress progress(true);
  ReconstructionOptions opt;
  opt.focal_px = 140.0 * 1.3;
  estimate_cameras(s.rec, opt, progress);
  EXPECT_FALSE(s.rec.focal_estimated);
  std::vector<Rigid3d> pred;
  for (auto& p : s.rec.poses) pred.push_back(p.cam_from_world);
  auto sim = align_camera_centers(pred, s.gt_cam_from_world);
  double worst = 0;
  for (size_t i = 0; i < pred.size(); ++i)
    worst = std::max(worst, (sim * camera_center(pred[i]) - camera_center(s.gt_cam_from_world[i])).norm());
  EXPECT_GT(worst, 0.01 * s.extent);
}

TEST(PipelineOracle, ExportsReadBack) {
  auto s = make_oracle_scene(5, 96, 64, 80.0);
  Progress progress(true);
  ReconstructionOptions opt;
  estimate_cameras(s.rec, opt, progress);
  // Make one image fail PnP: its confidence below the threshold everywhere.
  s.rec.conf.set(3, std::vector<float>(s.rec.conf[3].size(), 1.5f));
  estimate_cameras(s.rec, opt, progress);
  ASSERT_FALSE(s.rec.poses[3].ok);
  auto dir = fs::temp_directory_path() / ("r3_oracle_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  OutputOptions oo;
  oo.max_points = 2000;
  write_reconstruction(s.rec, dir.string(), oo);
  EXPECT_FALSE(fs::exists(dir.string() + ".partial"));
  EXPECT_THROW(write_reconstruction(s.rec, dir.string(), oo), Error);  // exists, no overwrite

  auto scene = SafetensorsFile::open((dir / "scene.safetensors").string());
  EXPECT_EQ(scene.at("pts3d").shape, (std::vector<int64_t>{5, 64, 96, 3}));
  auto ok = scene.at("pnp_ok").view<uint8_t>();
  EXPECT_EQ(ok[3], 0);
  EXPECT_EQ(ok[0], 1);
  EXPECT_TRUE(std::isnan(scene.at("world_from_cam").to_float()[3 * 16]));
  EXPECT_NE(scene.metadata.at("pnp_failed").find("view3.jpg"), std::string::npos);
  auto parent = scene.at("parent").view<int32_t>();
  EXPECT_EQ(parent[0], -1);
  EXPECT_EQ(parent[4], 3);

  auto cams = read_cameras_json((dir / "cameras.json").string());
  ASSERT_EQ(cams.size(), 4u);  // the failed image is left out
  EXPECT_EQ(cams[0].name, "view0.png");
  EXPECT_NEAR(cams[1].camera.fx, s.rec.focal_px, 1e-6);
  auto model = read_colmap((dir / "sparse" / "0").string());
  EXPECT_EQ(model.images.size(), 4u);
  EXPECT_LE(model.points3D.size(), 2000u);
  EXPECT_TRUE(fs::exists(dir / "images" / "view2.png"));
  EXPECT_FALSE(fs::exists(dir / "images" / "view3.png"));
  EXPECT_TRUE(fs::exists(dir / "points.ply"));

  OutputOptions over = oo;
  over.overwrite = true;
  EXPECT_NO_THROW(write_reconstruction(s.rec, dir.string(), over));
  fs::remove_all(dir);
}

// COLMAP itself reads the export of a reconstruction with a PnP failure and
// finds every other image registered. Without the `colmap` binary: skipped
// with a message, a failure under CI=true (the README lists the package).
TEST(PipelineOracle, ColmapReadsTheExport) {
  if (std::system("command -v colmap >/dev/null 2>&1") != 0) {
    if (r3::test::in_ci()) FAIL() << "colmap is not installed (apt-get install colmap) but CI=true";
    GTEST_SKIP() << "colmap binary not found; install the Debian package `colmap` to run this check";
  }
  auto s = make_oracle_scene(5, 96, 64, 80.0);
  Progress progress(true);
  ReconstructionOptions opt;
  s.rec.conf.set(3, std::vector<float>(s.rec.conf[3].size(), 1.5f));  // image 3 fails PnP
  estimate_cameras(s.rec, opt, progress);
  ASSERT_FALSE(s.rec.poses[3].ok);
  auto dir = fs::temp_directory_path() / ("r3_oracle_colmap_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  OutputOptions oo;
  oo.max_points = 2000;
  write_reconstruction(s.rec, dir.string(), oo);
  auto log = dir.string() + ".analyzer.txt";
  std::string cmd = "colmap model_analyzer --path '" + (dir / "sparse" / "0").string() + "' > '" + log + "' 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  std::ifstream in(log);
  std::string text((std::istreambuf_iterator<char>(in)), {});
  EXPECT_NE(text.find("Registered images: 4"), std::string::npos) << text;
  fs::remove(log);
  fs::remove_all(dir);
}

}  // namespace
