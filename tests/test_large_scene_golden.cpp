// Keyframes and the ensemble through reconstruct() on the tiny golden
// networks and 6 of the images of pipeline_tiny at 224, in one process (the
// networks are built once): a single keyframe named by a keyframe list as the
// plain run's root, and an ensemble of one, give the plain run bit for bit;
// keyframe pointmaps taken from an earlier forest keep the keyframes' maps
// exactly and register the rest.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "model/checkpoint/safetensors.h"
#include "model/network_from_checkpoint.h"
#include "model/networks.h"
#include "pipeline/reconstruction.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

namespace fs = std::filesystem;
using namespace r3;

namespace {

class LargeSceneGolden : public r3::test::VulkanTest {
 protected:
  // Loads the tiny networks and the image paths; false when the golden data are missing.
  bool setup() {
    const auto dir = r3::test::golden_path("pipeline_tiny");
    const auto dust3r = r3::test::golden_path("dust3r_tiny/model.pth");
    const auto regist3r = r3::test::golden_path("regist3r_tiny/model.pth");
    if (dir.empty() || dust3r.empty() || regist3r.empty()) return false;
    auto info = nlohmann::json::parse(std::ifstream(dir + "/case.json"));
    for (auto& name : info["images"]) paths_.push_back(dir + "/" + name.get<std::string>());
    paths_.resize(6);  // enough for three trees; the networks on lavapipe are the test's time
    d_ = std::make_unique<LoadedModel>(load_model(dust3r));
    r_ = std::make_unique<LoadedModel>(load_model(regist3r));
    dust3r_ = std::make_unique<Dust3rNetwork>(ctx(), d_->config, d_->lookup());
    regist3r_ = std::make_unique<Regist3RNetwork>(ctx(), r_->config, r_->lookup());
    return true;
  }
  Reconstruction run(const ReconstructionOptions& opt) {
    Progress progress(true);
    return reconstruct(paths_, *dust3r_, regist3r_.get(), opt, progress);
  }
  static ReconstructionOptions base() {
    ReconstructionOptions opt;
    opt.size = 224;
    opt.focal_px = 60.0;  // the tiny networks' own estimate is meaningless
    opt.min_conf = 0;     // and their confidences low: every pixel takes part in PnP
    return opt;
  }
  std::vector<std::string> paths_;
  std::unique_ptr<LoadedModel> d_, r_;
  std::unique_ptr<Dust3rNetwork> dust3r_;
  std::unique_ptr<Regist3RNetwork> regist3r_;
};

#define R3_REQUIRE_TINY()                                                        \
  if (!setup()) {                                                                \
    if (r3::test::in_ci()) FAIL() << "golden data missing under CI";             \
    GTEST_SKIP() << "golden data not found under " << r3::test::golden_dir();    \
  }

void expect_identical(const Reconstruction& a, const Reconstruction& b) {
  ASSERT_EQ(a.pts3d.size(), b.pts3d.size());
  EXPECT_EQ(a.focal_px, b.focal_px);
  for (size_t i = 0; i < a.pts3d.size(); ++i) {
    EXPECT_TRUE(same_values(a.pts3d[i], b.pts3d[i])) << "pts3d of image " << i;
    EXPECT_TRUE(same_values(a.conf[i], b.conf[i])) << "conf of image " << i;
    EXPECT_EQ(a.forest.parent[i], b.forest.parent[i]) << i;
    EXPECT_EQ(a.forest.depth[i], b.forest.depth[i]) << i;
    EXPECT_EQ(a.poses[i].ok, b.poses[i].ok) << i;
    EXPECT_EQ(a.poses[i].world_from_cam.matrix(), b.poses[i].world_from_cam.matrix()) << i;
    EXPECT_EQ(a.poses[i].cam_from_world.matrix(), b.poses[i].cam_from_world.matrix()) << i;
  }
}

}  // namespace

TEST_F(LargeSceneGolden, SingleKeyframeAtTheRootAndEnsembleOfOneAreThePlainRun) {
  R3_REQUIRE_TINY();
  const Reconstruction plain = run(base());
  int posed = 0;
  for (const auto& p : plain.poses) posed += p.ok;
  EXPECT_GT(posed, 0) << "PnP must find some poses for the comparison to mean something";

  const auto list = fs::temp_directory_path() / ("r3_keyframe_list_" + std::to_string(::getpid()) + ".txt");
  std::ofstream(list) << "# the plain run's root\n" << plain.images[size_t(plain.tree.root)].name << "\n";
  ReconstructionOptions opt = base();
  opt.keyframe_list = list.string();
  const Reconstruction single = run(opt);
  fs::remove(list);
  EXPECT_EQ(single.keyframe_source, "bootstrap");
  EXPECT_EQ(single.forest.roots, std::vector<int>{plain.tree.root});
  EXPECT_EQ(single.world_image, plain.tree.root);
  expect_identical(plain, single);

  opt = base();
  opt.ensemble = 1;
  const Reconstruction one = run(opt);
  ASSERT_TRUE(one.ensemble);
  EXPECT_EQ(one.ensemble->roots, std::vector<int>{plain.tree.root});
  EXPECT_EQ(one.ensemble->iterations, 0);
  expect_identical(plain, one);
}

TEST_F(LargeSceneGolden, KeyframePointmapsFromAnEarlierForest) {
  R3_REQUIRE_TINY();
  ReconstructionOptions opt = base();
  opt.keyframes = 3;
  opt.compress = 1;
  const Reconstruction first = run(opt);
  EXPECT_EQ(first.keyframe_source, "keyframe tree");
  EXPECT_EQ(first.forest.roots, (std::vector<int>{1, 3, 5}));
  EXPECT_EQ(first.keyframe_tree.num_nodes(), 3);
  for (size_t i = 0; i < first.pts3d.size(); ++i) {
    const auto p = first.pts3d[i];
    ASSERT_EQ(p.size(), size_t(224 * 224 * 3));  // every image registered
    for (float v : p) ASSERT_TRUE(std::isfinite(v));
  }
  // Its keyframes' pointmaps written as a keyframe-pointmaps file.
  const auto file = fs::temp_directory_path() / ("r3_kf_maps_" + std::to_string(::getpid()) + ".safetensors");
  std::vector<float> pts, conf;
  nlohmann::json names = nlohmann::json::array();
  for (int k : first.forest.roots) {
    pts.insert(pts.end(), first.pts3d[size_t(k)].begin(), first.pts3d[size_t(k)].end());
    conf.insert(conf.end(), first.conf[size_t(k)].begin(), first.conf[size_t(k)].end());
    names.push_back(first.images[size_t(k)].name);
  }
  write_safetensors(file.string(),
                    {{"pts3d", HostTensor::from_floats({3, 224, 224, 3}, pts)},
                     {"conf", HostTensor::from_floats({3, 224, 224}, conf)}},
                    {{"images", names.dump()}});
  opt.keyframe_pointmaps = file.string();
  const Reconstruction second = run(opt);
  fs::remove(file);
  EXPECT_EQ(second.keyframe_source, "file");
  EXPECT_EQ(second.world_image, -1);
  EXPECT_EQ(second.forest.parent, first.forest.parent);
  for (int k : first.forest.roots) {
    EXPECT_TRUE(same_values(second.pts3d[size_t(k)], first.pts3d[size_t(k)])) << "keyframe " << k;
    EXPECT_TRUE(same_values(second.conf[size_t(k)], first.conf[size_t(k)])) << "keyframe " << k;
  }
  // Images below the other keyframes are registered from the same maps with
  // the same aware feedback: the same pointmaps. Below the keyframe tree's
  // root they differ, since the first run fed that root back with ones (a
  // bootstrapped root) and a file's keyframes get c/(1+c).
  const int world_root = first.keyframe_tree.roots[0];
  int same = 0;
  for (size_t i = 0; i < second.pts3d.size(); ++i) {
    if (first.forest.depth[i] == 0) continue;
    if (first.forest.tree_root[i] != world_root) {
      EXPECT_TRUE(same_values(second.pts3d[i], first.pts3d[i])) << "image " << i;
      ++same;
    }
  }
  EXPECT_GT(same, 0);
}
