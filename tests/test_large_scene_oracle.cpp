// The keyframe forest and the K-root ensemble end to end after the network:
// a synthetic scene with known cameras, the networks replaced by an oracle
// registrar that knows each view's exact geometry but takes the frame from
// the parent's registered pointmap (a similarity fitted from the parent's
// true points to its registered ones, applied to the child's), so that a
// child registered from the wrong parent, a parent used before it was
// registered, or keyframes in different frames all show in the cameras.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <random>

#include "model/checkpoint/safetensors.h"
#include "pipeline/evaluation/pointcloud_metrics.h"
#include "pipeline/evaluation/pose_metrics.h"
#include "pipeline/evaluation/synthetic_scene.h"
#include "pipeline/geometry/similarity_alignment.h"
#include "pipeline/large_scene/keyframes.h"
#include "pipeline/reconstruction.h"
#include "pipeline/reconstruction_ensemble.h"
#include "pipeline/reconstruction_forest.h"
#include "pipeline/reconstruction_output.h"

namespace fs = std::filesystem;
using namespace r3;

namespace {

constexpr int kW = 96, kH = 64;
constexpr double kFocal = 80.0;

struct OracleScene {
  std::vector<SyntheticView> views;
  Reconstruction rec;  // images and affinity set
  double extent = 0;
};

// n cameras on a ring; the affinity falls with the ring distance, so the
// trees follow the ring.
OracleScene make_scene(int n) {
  OracleScene s;
  const auto scene = SyntheticScene::make_default();
  s.extent = scene.extent();
  const auto cam = PinholeCamera::from_focal(kW, kH, kFocal);
  const auto poses = synthetic_camera_ring(n, 1.2, 0.2, Eigen::Vector3d::Zero());
  s.rec.affinity.resize(n, n);
  for (int i = 0; i < n; ++i) {
    s.views.push_back(render_synthetic_view(scene, cam, poses[size_t(i)]));
    PreprocessedImage im;
    im.name = "view" + std::to_string(i) + ".jpg";
    im.width = kW;
    im.height = kH;
    im.rgb = cv::Mat(kH, kW, CV_8UC3);
    std::memcpy(im.rgb.data, s.views.back().rgb.data(), s.views.back().rgb.size());
    im.to_original = PixelMapping{kW, kH, kW, kH, 0, 0, kW, kH, kW, kH};
    s.rec.images.push_back(im);
    for (int j = 0; j < n; ++j) {
      const int ring = std::min(std::abs(i - j), n - std::abs(i - j));
      s.rec.affinity(i, j) = 1.0 - 0.05 * ring - 0.001 * ((i * 7 + j * 3) % 5);  // a little asymmetric noise
    }
  }
  return s;
}

class OracleRegistrar : public PointmapRegistrar {
 public:
  explicit OracleRegistrar(const std::vector<SyntheticView>& views) : views_(views) {}
  void bootstrap(int root, int, RegisteredPointmaps& maps) override {
    ++bootstraps;
    // The root's camera frame is the world.
    maps.set(size_t(root), views_[size_t(root)].xyz_cam, std::vector<float>(size_t(kW * kH), 20.f),
             std::vector<float>(size_t(kW * kH), 1.f));
  }
  void register_down(const RegistrationForest& forest, RegisteredPointmaps& maps) override {
    for (size_t d = 1; d < forest.levels.size(); ++d)
      for (int v : forest.levels[d]) {
        const int p = forest.parent[size_t(v)];
        if (maps.pts3d[size_t(p)].empty()) throw Error("parent " + std::to_string(p) + " used before it was registered");
        if (!maps.pts3d[size_t(v)].empty()) throw Error("image " + std::to_string(v) + " registered twice");
        const Similarity3d frame = umeyama_weighted(views_[size_t(p)].xyz_world, maps.pts3d[size_t(p)], {});
        std::vector<float> pts3d = views_[size_t(v)].xyz_world;
        apply_similarity(frame, pts3d);
        maps.set(size_t(v), std::move(pts3d), std::vector<float>(size_t(kW * kH), 20.f),
                 std::vector<float>(size_t(kW * kH), 0.95f));
        ++registered;
      }
  }
  int bootstraps = 0, registered = 0;

 private:
  const std::vector<SyntheticView>& views_;
};

// Every camera within 1% of the scene and 0.1 degree of the truth after the
// similarity alignment of the centres the evaluation uses.
void expect_cameras_recovered(const OracleScene& s) {
  std::vector<Rigid3d> pred, truth;
  for (size_t i = 0; i < s.views.size(); ++i) {
    ASSERT_TRUE(s.rec.poses[i].ok) << "image " << i << ": " << s.rec.poses[i].reason;
    pred.push_back(s.rec.poses[i].cam_from_world);
    truth.push_back(s.views[i].cam_from_world());
  }
  const auto sim = align_camera_centers(pred, truth);
  for (size_t i = 0; i < pred.size(); ++i) {
    EXPECT_LT((sim * camera_center(pred[i]) - camera_center(truth[i])).norm(), 0.01 * s.extent) << "camera " << i;
    EXPECT_LT(rotation_angle_deg(pred[i].rotation * sim.rotation.transpose(), truth[i].rotation), 0.1) << "camera " << i;
  }
}

void register_forest_into(OracleScene& s, const ReconstructionOptions& opt, OracleRegistrar& oracle,
                          const KeyframePointmaps* given = nullptr) {
  Progress progress(true);
  std::optional<KeyframePointmaps> none;
  const auto keyframes = choose_keyframes(s.rec.images, opt, &none);
  RegisteredPointmaps maps(s.rec.images.size());
  KeyframeForest kf = register_keyframe_forest(s.rec.affinity, keyframes, given, opt, oracle, maps, progress);
  s.rec.forest = kf.forest;
  s.rec.keyframe_tree = kf.keyframe_tree;
  s.rec.world_image = kf.world_image;
  s.rec.keyframe_source = kf.source;
  s.rec.pts3d = std::move(maps.pts3d);
  s.rec.conf = std::move(maps.conf);
  ReconstructionOptions camera = opt;
  if (given && given->focal_px) camera.focal_px = given->focal_px;
  estimate_cameras(s.rec, camera, progress);
}

}  // namespace

TEST(LargeSceneOracle, KeyframeForestRegistersEveryImage) {
  for (int compress : {0, 1}) {
    OracleScene s = make_scene(13);
    ReconstructionOptions opt;
    opt.keyframes = 3;
    opt.compress = compress;
    OracleRegistrar oracle(s.views);
    register_forest_into(s, opt, oracle);
    EXPECT_EQ(s.rec.keyframe_source, "keyframe tree");
    EXPECT_EQ(oracle.bootstraps, 1);  // only the keyframe tree's root
    EXPECT_EQ(oracle.registered, 12);  // 2 keyframes in their tree, then 10 images down the forest
    EXPECT_EQ(s.rec.forest.roots, (std::vector<int>{2, 6, 10}));
    // The world is the keyframe tree root's camera frame and gives the focal.
    EXPECT_EQ(s.rec.world_image, s.rec.keyframe_tree.roots[0]);
    EXPECT_NEAR(s.rec.focal_px, kFocal, 0.01 * kFocal);
    expect_cameras_recovered(s);
  }
}

TEST(LargeSceneOracle, KeyframePointmapsFromAFileInTheirOwnWorld) {
  OracleScene s = make_scene(11);
  ReconstructionOptions opt;
  opt.keyframes = 2;
  // The keyframes' pointmaps in a world of their own (a similarity of the scene's).
  Similarity3d elsewhere;
  elsewhere.scale = 2.5;
  elsewhere.rotation = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  elsewhere.translation = Eigen::Vector3d(4, -1, 2);
  KeyframePointmaps given;
  for (int k : equidistant_keyframes(2, 11)) {
    given.pts3d.push_back(s.views[size_t(k)].xyz_world);
    apply_similarity(elsewhere, given.pts3d.back());
    given.conf.push_back(std::vector<float>(size_t(kW * kH), 9.f));
  }
  given.focal_px = kFocal;
  OracleRegistrar oracle(s.views);
  register_forest_into(s, opt, oracle, &given);
  EXPECT_EQ(oracle.bootstraps, 0);
  EXPECT_EQ(oracle.registered, 9);
  EXPECT_EQ(s.rec.world_image, -1);
  expect_cameras_recovered(s);
  // Without a focal the world has no camera to estimate one from: refused by name.
  OracleScene t = make_scene(11);
  given.focal_px.reset();
  OracleRegistrar oracle2(t.views);
  try {
    register_forest_into(t, opt, oracle2, &given);
    FAIL() << "no focal: expected a refusal";
  } catch (const InvalidSetting& e) {
    EXPECT_EQ(e.setting(), "focal_px");
  }
}

TEST(LargeSceneOracle, KeyframePointmapsWithoutAUsableFocalAreRefusedEarly) {
  OracleScene s = make_scene(5);
  const auto file = (fs::temp_directory_path() / ("r3_kf_focal_" + std::to_string(::getpid()) + ".safetensors")).string();
  auto write = [&](std::optional<float> focal) {
    std::vector<std::pair<std::string, HostTensor>> t = {
        {"pts3d", HostTensor::from_floats({1, kH, kW, 3}, s.views[2].xyz_world)},
        {"conf", HostTensor::from_floats({1, kH, kW}, std::vector<float>(size_t(kW * kH), 3.f))}};
    if (focal) t.push_back({"focal", HostTensor::from_floats({1}, {*focal})});
    write_safetensors(file, t, {{"images", R"(["view2.jpg"])"}});
  };
  ReconstructionOptions opt;
  opt.keyframes = 1;
  opt.keyframe_pointmaps = file;
  std::optional<KeyframePointmaps> maps;
  for (std::optional<float> focal : {std::optional<float>(), std::optional<float>(0.0f)}) {
    write(focal);
    try {
      choose_keyframes(s.rec.images, opt, &maps);
      ADD_FAILURE() << "a keyframe file without a usable focal must be refused";
    } catch (const InvalidSetting& e) {
      EXPECT_EQ(e.setting(), "focal_px");
      EXPECT_NE(std::string(e.what()).find(file), std::string::npos) << e.what();
    }
    opt.focal_px = 80.0;  // a given focal makes the file's irrelevant
    EXPECT_EQ(choose_keyframes(s.rec.images, opt, &maps), std::vector<int>{2});
    opt.focal_px.reset();
  }
  write(81.5f);
  EXPECT_EQ(choose_keyframes(s.rec.images, opt, &maps), std::vector<int>{2});
  EXPECT_EQ(*maps->focal_px, 81.5);
  fs::remove(file);
}

TEST(LargeSceneOracle, SingleKeyframeIsThePlainBootstrap) {
  OracleScene s = make_scene(9);
  ReconstructionOptions opt;
  opt.keyframes = 1;
  OracleRegistrar oracle(s.views);
  register_forest_into(s, opt, oracle);
  EXPECT_EQ(s.rec.keyframe_source, "bootstrap");
  EXPECT_EQ(oracle.bootstraps, 1);
  EXPECT_TRUE(s.rec.keyframe_tree.roots.empty());
  const RegistrationTree plain = build_registration_tree(s.rec.affinity, opt.tree, 0, 4);
  EXPECT_EQ(s.rec.forest.parent, plain.parent);
  expect_cameras_recovered(s);
}

TEST(LargeSceneOracle, EnsembleOfThreeRootsRecoversTheCameras) {
  OracleScene s = make_scene(12);
  ReconstructionOptions opt;
  opt.ensemble = 3;
  OracleRegistrar oracle(s.views);
  Progress progress(true);
  reconstruct_ensemble(s.rec, oracle, opt, progress);
  ASSERT_TRUE(s.rec.ensemble);
  const auto& e = *s.rec.ensemble;
  EXPECT_EQ(oracle.bootstraps, 3);
  EXPECT_EQ(oracle.registered, 33);
  ASSERT_EQ(e.roots.size(), 3u);
  EXPECT_EQ(s.rec.world_image, e.roots[0]);
  EXPECT_LT(e.objective, 1e-6);  // exact geometry: the runs agree
  for (int i = 0; i < 12; ++i) {
    // The pointmap of the shallowest run, the roots from their own.
    const int run = e.pointmap_run[size_t(i)];
    for (size_t k = 0; k < 3; ++k) EXPECT_LE(e.depth[size_t(run)][size_t(i)], e.depth[k][size_t(i)]);
  }
  expect_cameras_recovered(s);
  // The output pointmaps share the ensemble's world: the truth maps onto all of them with one similarity.
  std::vector<float> truth, mine;
  for (int i = 0; i < 12; ++i) {
    truth.insert(truth.end(), s.views[size_t(i)].xyz_world.begin(), s.views[size_t(i)].xyz_world.end());
    mine.insert(mine.end(), s.rec.pts3d[size_t(i)].begin(), s.rec.pts3d[size_t(i)].end());
  }
  std::vector<float> mapped = truth;
  apply_similarity(umeyama_weighted(truth, mine, {}), mapped);
  double worst = 0;
  for (size_t p = 0; p < mine.size(); ++p) worst = std::max(worst, double(std::abs(mapped[p] - mine[p])));
  EXPECT_LT(worst, 1e-3 * s.extent);

  // The scene file says which run each pointmap came from.
  const auto dir = fs::temp_directory_path() / ("r3_ensemble_oracle_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  OutputOptions oo;
  oo.exports = {OutputFormat::Json};
  write_reconstruction(s.rec, dir.string(), oo);
  auto scene = SafetensorsFile::open((dir / "scene.safetensors").string());
  EXPECT_EQ(scene.at("ensemble_run").shape, std::vector<int64_t>{12});
  EXPECT_EQ(scene.at("ensemble_depth").shape, (std::vector<int64_t>{3, 12}));
  auto keyframe = scene.at("keyframe").view<uint8_t>();
  auto tree_root = scene.at("tree_root").view<int32_t>();
  for (int r : e.roots) {
    EXPECT_EQ(keyframe[size_t(r)], 1);
    EXPECT_EQ(tree_root[size_t(r)], -1);
  }
  EXPECT_EQ(std::count(keyframe.begin(), keyframe.end(), 1), 3);
  EXPECT_FALSE(scene.metadata.at("ensemble_roots").empty());
  EXPECT_EQ(scene.metadata.at("ensemble_iterations"), std::to_string(e.iterations));
  fs::remove_all(dir);
}

TEST(LargeSceneOracle, EnsembleOfOneIsThePlainRun) {
  OracleScene s = make_scene(8);
  ReconstructionOptions opt;
  opt.ensemble = 1;
  OracleRegistrar oracle(s.views);
  Progress progress(true);
  reconstruct_ensemble(s.rec, oracle, opt, progress);
  // The plain run: the usual root, its tree, estimate_cameras.
  OracleScene p = make_scene(8);
  p.rec.tree = build_registration_tree(p.rec.affinity, opt.tree, opt.compress);
  EXPECT_EQ(s.rec.ensemble->roots, std::vector<int>{p.rec.tree.root});
  OracleRegistrar oracle_plain(p.views);
  RegisteredPointmaps maps(8);
  oracle_plain.bootstrap(p.rec.tree.root, 0, maps);
  oracle_plain.register_down(forest_from_tree(p.rec.tree), maps);
  p.rec.pts3d = maps.pts3d;
  p.rec.conf = maps.conf;
  estimate_cameras(p.rec, opt, progress);
  EXPECT_EQ(s.rec.focal_px, p.rec.focal_px);
  for (int i = 0; i < 8; ++i) {
    EXPECT_TRUE(same_values(s.rec.pts3d[size_t(i)], p.rec.pts3d[size_t(i)])) << i;
    EXPECT_EQ(s.rec.poses[size_t(i)].world_from_cam.matrix(), p.rec.poses[size_t(i)].world_from_cam.matrix());
  }
}

TEST(LargeSceneOracle, WriterListsKeyframesAndTreeRoots) {
  OracleScene s = make_scene(10);
  ReconstructionOptions opt;
  opt.keyframes = 2;
  OracleRegistrar oracle(s.views);
  register_forest_into(s, opt, oracle);
  const auto dir = fs::temp_directory_path() / ("r3_forest_oracle_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  OutputOptions oo;
  oo.exports = {OutputFormat::Json};
  write_reconstruction(s.rec, dir.string(), oo);
  auto scene = SafetensorsFile::open((dir / "scene.safetensors").string());
  auto keyframe = scene.at("keyframe").view<uint8_t>();
  auto tree_root = scene.at("tree_root").view<int32_t>();
  auto parent = scene.at("parent").view<int32_t>();
  for (int i = 0; i < 10; ++i) {
    const bool is_kf = i == 2 || i == 7;
    EXPECT_EQ(keyframe[size_t(i)], is_kf ? 1 : 0) << i;
    EXPECT_EQ(tree_root[size_t(i)], is_kf ? -1 : s.rec.forest.tree_root[size_t(i)]) << i;
    EXPECT_EQ(parent[size_t(i)], s.rec.forest.parent[size_t(i)]) << i;
  }
  EXPECT_EQ(scene.metadata.at("keyframes"), R"(["view2.jpg","view7.jpg"])");
  EXPECT_EQ(scene.metadata.at("keyframe_source"), "keyframe tree");
  EXPECT_NE(scene.metadata.at("keyframe_tree").find("view"), std::string::npos);
  fs::remove_all(dir);
}
