// `regist3r eval` end to end: the oracle scene (the network replaced by exact
// pointmaps) reconstructed and written by the exporters `reconstruct` uses,
// then scored by the binary against its ground truth written as a COLMAP
// model, a cameras.json with a PLY, and a 7-Scenes sequence: near-perfect
// scores; a PnP failure counted; bad command lines refused with the flag named.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "pipeline/evaluation/seven_scenes_reader.h"
#include "pipeline/evaluation/synthetic_scene.h"
#include "pipeline/export/export_cameras_json.h"
#include "pipeline/export/export_colmap.h"
#include "pipeline/export/export_ply.h"
#include "pipeline/reconstruction_output.h"
#include "tests/support/cli_run.h"
#include "tests/support/oracle_scene.h"

namespace fs = std::filesystem;

namespace r3 {
namespace {

using test::run_regist3r;

class EvalCli : public test::ScratchDirTest {
 protected:
  EvalCli() : ScratchDirTest("r3_eval_cli_") {}

  // The oracle reconstruction in tmp_/out, its ground truth (the scene's own
  // world, not the root camera's frame) as COLMAP text in tmp_/gt_colmap
  // (points3D: the exact surface points of every pixel), as tmp_/gt.json + tmp_/gt.ply.
  void write_scene(int n, int failing = -1, double focal = 80.0) {
    scene_ = test::make_oracle_scene(n, 96, 64, focal);
    Progress progress(true);
    ReconstructionOptions opt;
    if (failing >= 0) scene_.rec.conf.set(size_t(failing), std::vector<float>(scene_.rec.conf[size_t(failing)].size(), 1.5f));
    estimate_cameras(scene_.rec, opt, progress);
    OutputOptions oo;
    oo.exports = {OutputFormat::Ply, OutputFormat::Colmap, OutputFormat::Json};
    write_reconstruction(scene_.rec, (tmp_ / "out").string(), oo);

    const Rigid3d world_from_root = scene_.world_from_cam[0];
    std::vector<RegisteredImage> images;
    PointCloud cloud;
    for (int i = 0; i < n; ++i) {
      RegisteredImage im;
      im.name = "VIEW" + std::to_string(i) + ".JPG";  // other case and extension than ours: matched by stem
      im.camera = PinholeCamera::from_focal(96, 64, focal);
      im.cam_from_world = scene_.world_from_cam[size_t(i)].inverse();
      images.push_back(im);
      const auto& pts = scene_.rec.pts3d[size_t(i)];
      for (size_t p = 0; p < pts.size() / 3; ++p) {  // every pixel
        cloud.xyz.push_back((world_from_root * Eigen::Vector3d(pts[3 * p], pts[3 * p + 1], pts[3 * p + 2])).cast<float>());
        cloud.rgb.push_back({128, 128, 128});
        cloud.conf.push_back(1);
        cloud.image_index.push_back(i);
        cloud.pixel_index.push_back(int32_t(p));
      }
    }
    fs::create_directories(tmp_ / "gt_colmap");
    write_colmap_text(build_colmap_model(images, cloud), (tmp_ / "gt_colmap").string());
    write_cameras_json((tmp_ / "gt.json").string(), images);
    write_ply((tmp_ / "gt.ply").string(), cloud);
  }

  nlohmann::json eval_json(const std::string& args, std::string* output = nullptr) {
    const std::string json = (tmp_ / "report.json").string();
    fs::remove(json);
    const auto r = run_regist3r("eval " + args + " --json '" + json + "'");
    if (output) *output = r.output;
    EXPECT_EQ(r.status, 0) << r.output;
    std::ifstream in(json);
    if (!in) return {};
    return nlohmann::json::parse(in);
  }

  // The quoted path of `rel` (appended, not "'" + path: GCC 12 warns falsely, -Wrestrict, on that form).
  std::string q(const std::string& rel) const {
    std::string quoted = "'";
    quoted += (tmp_ / rel).string();
    quoted += "'";
    return quoted;
  }
  test::OracleScene scene_;
};

void expect_perfect_poses(const nlohmann::json& j, size_t n, double extent) {
  EXPECT_EQ(j["matching"]["evaluated"], n);
  EXPECT_EQ(j["matching"]["valid_predictions"], n);
  EXPECT_EQ(j["pose"]["num_pairs"], n * (n - 1) / 2);
  for (const char* k : {"RRA@5", "RTA@5", "RRA@30", "RTA@30"}) EXPECT_EQ(j["pose"][k]["value"], 1.0) << k;
  EXPECT_GT(j["pose"]["mAA@30"]["value"].get<double>(), 0.96);
  EXPECT_LT(j["ATE"]["value"].get<double>(), 1e-3 * extent);
  EXPECT_FALSE(j["pose"]["RRA@5"]["definition"].get<std::string>().empty());
}

TEST_F(EvalCli, OracleReconstructionScoresNearPerfectAgainstColmapGroundTruth) {
  write_scene(5);
  std::string out;
  const auto j = eval_json("--pred " + q("out") + " --gt " + q("gt_colmap"), &out);
  expect_perfect_poses(j, 5, scene_.extent);
  EXPECT_EQ(j["prediction"]["format"], "reconstruct");
  EXPECT_EQ(j["ground_truth"]["format"], "colmap-text");
  // The similarity maps the root camera's frame onto the scene's world at scale 1.
  EXPECT_NEAR(j["ATE"]["alignment"]["scale"].get<double>(), 1.0, 1e-3);
  const auto& pc = j["point_cloud"];
  ASSERT_FALSE(pc.contains("skipped")) << pc.dump();
  const double voxel = pc["voxel_size"];
  EXPECT_NEAR(voxel, pc["ground_truth_diagonal"].get<double>() / 500, 1e-9);
  // The prediction is mapped into the ground-truth frame before both are
  // downsampled on the same grid: the same surface points give the same
  // centroids, up to the float32 rounding of the poses (~1e-7 measured).
  EXPECT_LT(pc["accuracy"]["value"].get<double>(), 1e-5 * scene_.extent);
  EXPECT_LT(pc["completion"]["value"].get<double>(), 1e-5 * scene_.extent);
  EXPECT_LT(pc["accuracy"]["value"].get<double>(), voxel);
  EXPECT_EQ(pc["prediction_points_raw"], 5 * 96 * 64);
  EXPECT_LT(pc["prediction_points"].get<int>(), 5 * 96 * 64);  // downsampled
  EXPECT_GT(pc["icp"]["final_inlier_fraction"].get<double>(), 0.99);
  EXPECT_NE(out.find("RRA"), std::string::npos) << out;
  EXPECT_NE(out.find("Acc"), std::string::npos) << out;

  // Without downsampling the clouds are the same exact surface points: ~0.
  const auto exact = eval_json("--pred " + q("out") + " --gt " + q("gt_colmap") + " --voxel off");
  EXPECT_EQ(exact["point_cloud"]["voxel_size"], 0.0);
  EXPECT_LT(exact["point_cloud"]["accuracy"]["value"].get<double>(), 1e-5 * scene_.extent);
  EXPECT_LT(exact["point_cloud"]["completion_median"]["value"].get<double>(), 1e-5 * scene_.extent);
  EXPECT_EQ(exact["point_cloud"]["prediction_points"], 5 * 96 * 64);

  // The exported points.ply as the predicted cloud (--pred-points): the same surface.
  const auto ply = eval_json("--pred " + q("out") + " --gt " + q("gt_colmap") + " --pred-points " + q("out/points.ply"));
  EXPECT_NE(ply["point_cloud"]["prediction_source"].get<std::string>().find("points.ply"), std::string::npos);
  EXPECT_LT(ply["point_cloud"]["accuracy"]["value"].get<double>(), 1e-5 * scene_.extent);

  // Our COLMAP export as the prediction (another tool's model), cameras.json + PLY as the ground truth.
  const auto colmap = eval_json("--pred " + q("out/sparse/0") + " --gt " + q("gt.json") + " --points " + q("gt.ply"));
  expect_perfect_poses(colmap, 5, scene_.extent);
  EXPECT_EQ(colmap["prediction"]["format"], "colmap-binary");
  EXPECT_EQ(colmap["ground_truth"]["format"], "cameras-json");
  ASSERT_FALSE(colmap["point_cloud"].contains("skipped")) << colmap["point_cloud"].dump();
  EXPECT_LT(colmap["point_cloud"]["accuracy"]["value"].get<double>(), 1e-5 * scene_.extent);
  EXPECT_LT(colmap["point_cloud"]["completion"]["value"].get<double>(), 1e-5 * scene_.extent);
}

TEST_F(EvalCli, PnpFailureIsAFailureInEveryMetric) {
  write_scene(5, /*failing=*/3);
  std::string out;
  const auto j = eval_json("--pred " + q("out") + " --gt " + q("gt_colmap") + " --no-points", &out);
  EXPECT_EQ(j["matching"]["evaluated"], 5);
  EXPECT_EQ(j["matching"]["failed_predictions"], nlohmann::json::array({"VIEW3.JPG"}));
  EXPECT_EQ(j["pose"]["num_failed_pairs"], 4);
  EXPECT_DOUBLE_EQ(j["pose"]["RRA@30"]["value"].get<double>(), 6.0 / 10.0);
  EXPECT_DOUBLE_EQ(j["pose"]["RTA@30"]["value"].get<double>(), 6.0 / 10.0);
  EXPECT_EQ(j["ATE"]["num_missing"], 1);
  EXPECT_EQ(j["point_cloud"]["skipped"], "not requested (--no-points)");
  EXPECT_NE(out.find("without a predicted pose (failures in every metric): 1: VIEW3.JPG"), std::string::npos) << out;
}

TEST_F(EvalCli, SevenScenesSequenceGroundTruth) {
  // The oracle cameras as a 7-Scenes sequence: their poses, and depth maps
  // rendered exactly at 640x480 with the dataset's nominal intrinsics, in
  // millimetres (the back-projection's units are metres, the scene's units).
  // Focal 100 at 96x64 sees less than the Kinect's 585 at 640x480 (half-angle
  // tangents 0.48 < 0.55 and 0.32 < 0.41): every predicted point has reference
  // points around it.
  write_scene(4, -1, 100.0);
  fs::create_directories(tmp_ / "seq");
  const SyntheticScene room = SyntheticScene::make_default();
  const PinholeCamera kinect{640, 480, 585, 585, 320, 240};
  for (int i = 0; i < 4; ++i) {
    const std::string stem = (tmp_ / "seq" / ("frame-00000" + std::to_string(i))).string();
    write_seven_scenes_pose(stem + ".pose.txt", scene_.world_from_cam[size_t(i)]);
    const SyntheticView view = render_synthetic_view(room, kinect, scene_.world_from_cam[size_t(i)]);
    cv::Mat depth(480, 640, CV_16UC1);
    for (int p = 0; p < 640 * 480; ++p) depth.at<uint16_t>(p / 640, p % 640) = uint16_t(std::lround(view.depth[size_t(p)] * 1000));
    depth.at<uint16_t>(0, 0) = kSevenScenesInvalidDepth;
    ASSERT_TRUE(cv::imwrite(stem + ".depth.png", depth));
  }
  // Our prediction is named view<i>: the same model under the dataset's colour
  // names (as another tool's COLMAP model would be): rewrite images.txt.
  const std::string images_txt = (tmp_ / "out/sparse/0/images.txt").string();
  std::ifstream in(images_txt);
  std::string text((std::istreambuf_iterator<char>(in)), {});
  in.close();
  for (int i = 0; i < 4; ++i) {
    const std::string from = "view" + std::to_string(i) + ".png", to = "frame-00000" + std::to_string(i) + ".color.png";
    text.replace(text.find(from), from.size(), to);
  }
  fs::create_directories(tmp_ / "pred_colmap");
  std::ofstream(tmp_ / "pred_colmap/images.txt") << text;
  fs::copy_file(tmp_ / "out/sparse/0/cameras.txt", tmp_ / "pred_colmap/cameras.txt");
  fs::copy_file(tmp_ / "out/sparse/0/points3D.txt", tmp_ / "pred_colmap/points3D.txt");
  const auto j = eval_json("--pred " + q("pred_colmap") + " --gt " + q("seq") + " --depth-stride 4");
  expect_perfect_poses(j, 4, scene_.extent);
  EXPECT_EQ(j["ground_truth"]["format"], "7scenes");
  const auto& pc = j["point_cloud"];
  ASSERT_FALSE(pc.contains("skipped")) << pc.dump();
  EXPECT_EQ(pc["depth_stride"], 4);
  EXPECT_EQ(pc["ground_truth_points_raw"], 4 * (160 * 120 - 1));
  // The predicted points (96x64 per view) lie on the depth cloud's surfaces
  // up to its millimetre rounding and the two voxel grids' centroids (measured
  // Acc 4.3 mm, median 3.2 mm; a unit slip, mm for m, would be metres). The
  // reference sees more than the prediction (wider field of view): Comp is
  // large in the mean (measured 0.136) but small in the median (0.020).
  EXPECT_LT(pc["accuracy"]["value"].get<double>(), 0.01);
  EXPECT_LT(pc["accuracy_median"]["value"].get<double>(), 0.01);
  EXPECT_LT(pc["completion_median"]["value"].get<double>(), 0.04);
  EXPECT_GT(pc["completion"]["value"].get<double>(), 3 * pc["accuracy"]["value"].get<double>());
  // ICP, started from the exact camera alignment, stays within a few millimetres of it.
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(pc["alignment"]["translation"][k].get<double>(), pc["camera_alignment"]["translation"][k].get<double>(), 0.01);
}

TEST_F(EvalCli, HelpAndBadCommandLines) {
  const auto help = run_regist3r("eval --help");
  EXPECT_EQ(help.status, 0) << help.output;
  for (const char* flag : {"--pred", "--gt ", "--gt-format", "--points", "--pred-points", "--no-points", "--min-conf",
                           "--voxel", "--icp-threshold", "--icp-iterations", "--icp-tolerance", "--depth-stride", "--json"})
    EXPECT_NE(help.output.find(flag), std::string::npos) << flag << "\n" << help.output;
  write_scene(3);
  auto r = run_regist3r("eval --pred " + q("out"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("missing required option --gt"), std::string::npos) << r.output;
  r = run_regist3r("eval --pred " + q("out") + " --gt " + q("gt_colmap") + " --gt-format kitti");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("option --gt-format: unknown ground-truth format 'kitti'"), std::string::npos) << r.output;
  r = run_regist3r("eval --pred " + q("out") + " --gt " + q("gt_colmap") + " --icp-iterations -2");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("option --icp-iterations"), std::string::npos) << r.output;
  r = run_regist3r("eval --pred " + q("out") + " --gt " + q("nowhere"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("nowhere does not exist"), std::string::npos) << r.output;
  r = run_regist3r("eval --pred " + q("out") + " --gt " + q("gt_colmap") + " --points " + q("missing.ply"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("missing.ply"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace r3
