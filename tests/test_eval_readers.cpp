// The ground-truth and prediction readers of `regist3r eval` (7-Scenes, DTU,
// COLMAP, cameras.json, our output folder) and the matching by image name:
// round trips on generated data, and malformed files refused with the file
// and line named.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "pipeline/evaluation/dtu_reader.h"
#include "pipeline/evaluation/evaluation_inputs.h"
#include "pipeline/evaluation/image_matching.h"
#include "pipeline/evaluation/seven_scenes_reader.h"
#include "pipeline/evaluation/synthetic_scene.h"
#include "pipeline/export/export_cameras_json.h"
#include "pipeline/export/export_colmap.h"
#include "pipeline/export/export_ply.h"
#include "tests/support/cli_run.h"

namespace fs = std::filesystem;

namespace r3 {
namespace {

class EvalReaders : public test::ScratchDirTest {
 protected:
  EvalReaders() : ScratchDirTest("r3_eval_readers_") {}
  std::string path(const std::string& rel) const { return (tmp_ / rel).string(); }
  void write(const std::string& rel, const std::string& text) const {
    fs::create_directories((tmp_ / rel).parent_path());
    std::ofstream(tmp_ / rel) << text;
  }
};

std::vector<Rigid3d> ring_world_from_cam(int n) { return synthetic_camera_ring(n, 1.3, 0.1, Eigen::Vector3d::Zero()); }

// The error message of `f`, or "" when it does not throw.
template <class F>
std::string error_of(F f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

void expect_same_pose(const Rigid3d& a, const Rigid3d& b, double tol) {
  EXPECT_LT((a.rotation - b.rotation).cwiseAbs().maxCoeff(), tol);
  EXPECT_LT((a.translation - b.translation).cwiseAbs().maxCoeff(), tol);
}

TEST_F(EvalReaders, SevenScenesRoundTripAndDepthCloud) {
  const auto poses = ring_world_from_cam(3);
  const std::string seq = path("seq-01");
  fs::create_directories(seq);
  for (int i = 0; i < 3; ++i) {
    char stem[32];
    std::snprintf(stem, sizeof stem, "frame-%06d", i);
    write_seven_scenes_pose(seq + "/" + stem + ".pose.txt", poses[size_t(i)]);
    cv::Mat depth(480, 640, CV_16UC1, cv::Scalar(2000));  // a plane 2 m ahead
    depth.at<uint16_t>(0, 0) = kSevenScenesInvalidDepth;
    depth.at<uint16_t>(1, 0) = 0;
    cv::imwrite(seq + "/" + stem + ".depth.png", depth);
  }
  EXPECT_TRUE(is_seven_scenes_sequence(seq));
  const PosedImageSet set = read_seven_scenes(seq);
  ASSERT_EQ(set.images.size(), 3u);
  EXPECT_EQ(set.images[1].name, "frame-000001.color.png");
  for (int i = 0; i < 3; ++i) expect_same_pose(set.images[size_t(i)].cam_from_world, poses[size_t(i)].inverse(), 1e-12);
  const auto gt = read_ground_truth(seq, GroundTruthFormat::Auto, "", true);
  EXPECT_EQ(gt.cameras.format, "7scenes");
  EXPECT_TRUE(gt.cloud.depth_frames);

  // Depth cloud of frame 0 at stride 1: every pixel but the two invalid ones,
  // each at camera depth 2 with the nominal intrinsics.
  const auto cloud = seven_scenes_depth_cloud(std::span(set.images).first(1), 1);
  ASSERT_EQ(cloud.size(), size_t(640 * 480 - 2));
  const Rigid3d cam_from_world = set.images[0].cam_from_world;
  // Row 0 loses pixel (0, 0) only: the first point is pixel (u=1, v=0).
  const Eigen::Vector3d first = cam_from_world * cloud[0].cast<double>();
  EXPECT_NEAR(first.z(), 2.0, 1e-5);
  EXPECT_NEAR(first.x(), (1 - 320.0) * 2 / 585.0, 1e-5);
  EXPECT_NEAR(first.y(), (0 - 240.0) * 2 / 585.0, 1e-5);
  EXPECT_EQ(seven_scenes_depth_cloud(std::span(set.images).first(1), 4).size(), size_t(160 * 120 - 1));
}

TEST_F(EvalReaders, SevenScenesMalformedFilesNameFileAndLine) {
  const std::string seq = path("seq");
  auto pose_text = [](const std::string& row2, const std::string& row3 = "0 0 1 0") {
    return "1 0 0 0\n" + row2 + "\n" + row3 + "\n0 0 0 1\n";
  };
  write("seq/frame-000000.pose.txt", pose_text("0 1 0"));
  std::string msg = error_of([&] { read_seven_scenes(seq); });
  EXPECT_NE(msg.find("frame-000000.pose.txt:2"), std::string::npos) << msg;
  EXPECT_NE(msg.find("expected 4 numbers"), std::string::npos) << msg;
  write("seq/frame-000000.pose.txt", pose_text("0 1 0 0", "0 0 nan 0"));
  msg = error_of([&] { read_seven_scenes(seq); });
  EXPECT_NE(msg.find("frame-000000.pose.txt:3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("not finite"), std::string::npos) << msg;
  write("seq/frame-000000.pose.txt", pose_text("0 1.5 0 0"));  // scaled axis: not a rotation
  msg = error_of([&] { read_seven_scenes(seq); });
  EXPECT_NE(msg.find("frame-000000.pose.txt:1-3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("not orthonormal"), std::string::npos) << msg;
  write("seq/frame-000000.pose.txt", "1 0 0 0\n0 1 0 0\n0 0 1 0\n");
  msg = error_of([&] { read_seven_scenes(seq); });
  EXPECT_NE(msg.find("frame-000000.pose.txt"), std::string::npos) << msg;
  EXPECT_NE(msg.find("ends after 3 of 4"), std::string::npos) << msg;
  write("seq/frame-000000.pose.txt", pose_text("0 1 0 0"));
  const PosedImageSet set = read_seven_scenes(seq);
  msg = error_of([&] { seven_scenes_depth_cloud(set.images, 1); });
  EXPECT_NE(msg.find("frame-000000.depth.png"), std::string::npos) << msg;
  EXPECT_NE(msg.find("missing"), std::string::npos) << msg;
  cv::imwrite(seq + "/frame-000000.depth.png", cv::Mat(480, 640, CV_8UC1, cv::Scalar(3)));
  msg = error_of([&] { seven_scenes_depth_cloud(set.images, 1); });
  EXPECT_NE(msg.find("16-bit"), std::string::npos) << msg;
  EXPECT_NE(error_of([&] { read_seven_scenes(path("nothing")); }), "");
}

TEST_F(EvalReaders, DtuCamerasAndCalibrationRoundTrip) {
  const auto poses = ring_world_from_cam(4);
  Eigen::Matrix3d K;
  K << 2892.3, 0.1, 823.2, 0, 2883.1, 619.0, 0, 0, 1;
  for (int i = 0; i < 4; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "Cameras/%08d_cam.txt", i);
    fs::create_directories(path("scan1/Cameras"));
    write_dtu_cam_txt(path("scan1/" + std::string(name)), poses[size_t(i)].inverse(), K);
    // The calibration form: P = K [R | t], scaled by an arbitrary factor (and its sign).
    Eigen::Matrix<double, 3, 4> P;
    P.leftCols<3>() = K * poses[size_t(i)].inverse().rotation;
    P.col(3) = K * poses[size_t(i)].inverse().translation;
    P *= (i % 2 ? -0.37 : 12.0);
    std::snprintf(name, sizeof name, "pos_%03d.txt", i + 1);
    std::ostringstream text;
    text.precision(17);
    for (int r = 0; r < 3; ++r) text << P(r, 0) << ' ' << P(r, 1) << ' ' << P(r, 2) << ' ' << P(r, 3) << '\n';
    write("calib/Calibration/cal18/" + std::string(name), text.str());
  }
  write("scan1/STL/stl001_total.ply", "");
  EXPECT_EQ(dtu_reference_cloud(path("scan1")), path("scan1/STL/stl001_total.ply"));
  const PosedImageSet cams = read_dtu(path("scan1"));
  ASSERT_EQ(cams.images.size(), 4u);
  EXPECT_EQ(cams.images[2].name, "00000002");
  for (int i = 0; i < 4; ++i) expect_same_pose(cams.images[size_t(i)].cam_from_world, poses[size_t(i)].inverse(), 1e-12);
  const PosedImageSet calib = read_dtu(path("calib"));
  ASSERT_EQ(calib.images.size(), 4u);
  EXPECT_EQ(calib.images[0].name, "rect_001");
  for (int i = 0; i < 4; ++i) expect_same_pose(calib.images[size_t(i)].cam_from_world, poses[size_t(i)].inverse(), 1e-9);
  EXPECT_EQ(read_ground_truth(path("calib"), GroundTruthFormat::Auto, "", false).cameras.format, "dtu");
}

TEST_F(EvalReaders, DtuMalformedFilesNameFileAndLine) {
  write("scan/Cameras/00000000_cam.txt", "extrinsic\n1 0 0 0\n0 1 0 0\n0 0 1\n0 0 0 1\n\nintrinsic\n1 0 0\n0 1 0\n0 0 1\n");
  std::string msg = error_of([&] { read_dtu(path("scan")); });
  EXPECT_NE(msg.find("00000000_cam.txt:4"), std::string::npos) << msg;
  write("scan/Cameras/00000000_cam.txt", "extrinsic\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  msg = error_of([&] { read_dtu(path("scan")); });
  EXPECT_NE(msg.find("no 'intrinsic'"), std::string::npos) << msg;
  write("scan/Cameras/00000000_cam.txt", "1 0 0 0\n");
  msg = error_of([&] { read_dtu(path("scan")); });
  EXPECT_NE(msg.find("no 'extrinsic'"), std::string::npos) << msg;
  write("scan/Cameras/00000000_cam.txt", "extrinsic\n1 0 0 0\n0 -1 0 0\n0 0 1 0\n0 0 0 1\nintrinsic\n1 0 0\n0 1 0\n0 0 1\n");
  msg = error_of([&] { read_dtu(path("scan")); });
  EXPECT_NE(msg.find("determinant < 0"), std::string::npos) << msg;
  write("cal/Calibration/cal18/pos_001.txt", "1 0 0 0\n0 1 0 0\n0 0 0 1\n");
  msg = error_of([&] { read_dtu(path("cal")); });
  EXPECT_NE(msg.find("pos_001.txt:1-3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("singular"), std::string::npos) << msg;
  write("cal/Calibration/cal18/pos_001.txt", "1 0 0 0\n0 1 0 0\n0 0 1 x\n");
  msg = error_of([&] { read_dtu(path("cal")); });
  EXPECT_NE(msg.find("pos_001.txt:3: 'x' is not a number"), std::string::npos) << msg;
}

TEST_F(EvalReaders, ColmapAndCamerasJsonRoundTrip) {
  const auto poses = ring_world_from_cam(5);
  std::vector<RegisteredImage> images;
  for (int i = 0; i < 5; ++i) {
    RegisteredImage im;
    im.name = "IMG_" + std::to_string(i) + ".JPG";
    im.camera = PinholeCamera::from_focal(64, 48, 50);
    im.cam_from_world = poses[size_t(i)].inverse();
    images.push_back(im);
  }
  PointCloud cloud;
  for (int k = 0; k < 7; ++k) {
    cloud.xyz.emplace_back(0.1f * k, 0.2f, 1.5f);
    cloud.rgb.push_back({1, 2, 3});
    cloud.conf.push_back(5);
    cloud.image_index.push_back(k % 5);
    cloud.pixel_index.push_back(k);
  }
  const ColmapModel model = build_colmap_model(images, cloud);
  fs::create_directories(path("text"));
  fs::create_directories(path("bin/sparse/0"));
  write_colmap_text(model, path("text"));
  write_colmap_binary(model, path("bin/sparse/0"));
  for (const std::string& dir : {path("text"), path("bin")}) {
    const GroundTruth gt = read_ground_truth(dir, GroundTruthFormat::Auto, "", true);
    ASSERT_EQ(gt.cameras.images.size(), 5u) << dir;
    EXPECT_EQ(gt.cloud.points.size(), 7u);
    for (int i = 0; i < 5; ++i) {
      EXPECT_EQ(gt.cameras.images[size_t(i)].name, images[size_t(i)].name);
      expect_same_pose(gt.cameras.images[size_t(i)].cam_from_world, images[size_t(i)].cam_from_world, 1e-9);
    }
    const Prediction pred = read_prediction(dir, 6, "", true);
    EXPECT_EQ(pred.cameras.images.size(), 5u);
    EXPECT_FALSE(pred.cameras.lists_inputs);
  }
  EXPECT_EQ(read_ground_truth(path("text"), GroundTruthFormat::Auto, "", false).cameras.format, "colmap-text");
  EXPECT_EQ(read_ground_truth(path("bin"), GroundTruthFormat::Colmap, "", false).cameras.format, "colmap-binary");

  fs::create_directories(path("cams"));
  write_cameras_json(path("cams/cameras.json"), images);
  const GroundTruth js = read_ground_truth(path("cams"), GroundTruthFormat::Auto, "", false);
  EXPECT_EQ(js.cameras.format, "cameras-json");
  ASSERT_EQ(js.cameras.images.size(), 5u);
  for (int i = 0; i < 5; ++i) expect_same_pose(js.cameras.images[size_t(i)].cam_from_world, images[size_t(i)].cam_from_world, 1e-12);

  // A scaled rotation in cameras.json, a non-unit quaternion in images.txt.
  images[2].cam_from_world.rotation *= 1.01;
  write_cameras_json(path("bad.json"), images);
  std::string msg = error_of([&] { read_ground_truth(path("bad.json"), GroundTruthFormat::Auto, "", false); });
  EXPECT_NE(msg.find("images[2] (IMG_2.JPG).world_from_cam"), std::string::npos) << msg;
  EXPECT_NE(msg.find("not orthonormal"), std::string::npos) << msg;
  ColmapModel bad = model;
  bad.images.begin()->second.qvec *= 2;
  fs::create_directories(path("badcolmap"));
  write_colmap_text(bad, path("badcolmap"));
  msg = error_of([&] { read_ground_truth(path("badcolmap"), GroundTruthFormat::Auto, "", false); });
  EXPECT_NE(msg.find("image 1 (IMG_0.JPG)"), std::string::npos) << msg;
  EXPECT_NE(msg.find("norm"), std::string::npos) << msg;
  // Unknown layouts and formats.
  fs::create_directories(path("empty"));
  msg = error_of([&] { read_ground_truth(path("empty"), GroundTruthFormat::Auto, "", false); });
  EXPECT_NE(msg.find("format not recognised"), std::string::npos) << msg;
  EXPECT_THROW(parse_ground_truth_format("kitti"), Error);
  EXPECT_NE(error_of([&] { read_prediction(path("nope"), 6, "", false); }).find("does not exist"), std::string::npos);
}

PosedImageSet named(std::vector<std::string> names, bool lists_inputs = false) {
  PosedImageSet s;
  s.path = "set";
  s.lists_inputs = lists_inputs;
  for (auto& n : names) s.images.push_back({n, Rigid3d{}, true, ""});
  return s;
}

TEST(ImageMatching, StemCaseInsensitiveMissingAndUnmatchedBothSides) {
  EXPECT_EQ(image_match_key("dir/IMG_0001.JPG"), "img_0001");
  EXPECT_EQ(image_match_key("frame-000001.color.png"), "frame-000001.color");
  EXPECT_EQ(image_match_key("rect_012_3_r5000.png"), "rect_012");
  EXPECT_EQ(image_match_key(".hidden"), ".hidden");
  PosedImageSet pred = named({"a.png", "B.jpg", "extra.png", "c.png"});
  pred.images[3].valid = false;  // listed, no pose
  const PosedImageSet gt = named({"A.JPG", "b.png", "c.jpg", "d.jpg"});
  MatchedImages m = match_images(pred, gt);
  EXPECT_EQ(m.names, (std::vector<std::string>{"A.JPG", "b.png", "c.jpg", "d.jpg"}));
  EXPECT_EQ(m.missing, std::vector<std::string>{"d.jpg"});
  EXPECT_EQ(m.failed, std::vector<std::string>{"c.jpg"});
  EXPECT_EQ(m.unmatched_pred, std::vector<std::string>{"extra.png"});
  EXPECT_TRUE(m.unmatched_gt.empty());
  EXPECT_EQ(m.num_valid(), 2u);
  // A prediction that lists its inputs: ground truth outside them is not evaluated.
  pred.lists_inputs = true;
  m = match_images(pred, gt);
  EXPECT_EQ(m.names.size(), 3u);
  EXPECT_EQ(m.unmatched_gt, std::vector<std::string>{"d.jpg"});
  EXPECT_TRUE(m.missing.empty());
  // Same stem twice on one side; nothing in common.
  std::string msg = error_of([&] { match_images(named({"x.png", "X.jpg"}), gt); });
  EXPECT_NE(msg.find("'x.png' and 'X.jpg'"), std::string::npos) << msg;
  msg = error_of([&] { match_images(named({"q.png"}, true), gt); });
  EXPECT_NE(msg.find("no image of the prediction"), std::string::npos) << msg;
}

}  // namespace
}  // namespace r3
