// The official pipeline (pipeline_tiny): 8 real images at 224, tiny DUSt3R +
// Regist3R weights; and pipeline_shared_encoder, the same with a Regist3R whose
// target encoder is DUSt3R's (the features are reused: checked, not assumed).
// - End to end through the CLI: the registration parents exact, per image
//   pts3d and conf within the bounds below (conf where the parent's pointmap
//   is resolved in float32, see below); with float16 weight storage (the
//   default where supported) looser bounds.
// - Step by step: every Regist3R step, fed the official parent outputs, gives
//   the official child's pts3d and conf within the step bounds, at every depth.
// Each bound is about 10x the largest error measured over all cases (lavapipe,
// Mesa 22.3; every run prints its figures as "[ measured ]" lines).
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "model/architecture/pointmap_normalization.h"
#include "model/checkpoint/safetensors.h"
#include "model/network_from_checkpoint.h"
#include "model/networks.h"
#include "pipeline/image/preprocess.h"
#include "pipeline/reconstruction.h"
#include "pipeline/reconstruction_steps.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

namespace fs = std::filesystem;
using namespace r3;

namespace {

// End to end, float32 weights. pts3d measured <= 2.3e-7 relative, 2.7e-7 centred.
constexpr double kPts3dTolerance = 2.5e-6;
// conf: a child's confidence follows its parent's pointmap to the last bit, so
// its error scales with 1 / (float steps the parent's spread spans, see
// float_steps_of_spread): measured over every f32 case of pipeline_tiny and
// pipeline_shared_encoder, rel * steps <= 0.02 and centred * steps <= 3.6
// (7.4 to 1.9e4 steps); the root's own error (no parent) 4.7e-8 relative,
// 5.7e-6 centred. One law for both cases, each bound 9-32x what was measured:
//   rel <= max(5e-7, 0.2 / steps), centred <= max(6e-5, 40 / steps).
constexpr double kConfRelFloor = 5e-7, kConfCenteredFloor = 6e-5, kConfRelPerStep = 0.2, kConfCenteredPerStep = 40;
// End to end, float16 weights (MST k0): pts3d measured <= 2.9e-4 relative,
// 3.4e-4 centred; conf <= 1.1e-4 relative (1.4e-4 in an earlier measurement).
// pipeline_lively (pointmaps keep their spread: no float32 rounding pattern to
// follow, one bound at every depth), end to end and step by step alike: pts3d
// measured <= 1.5e-6 relative, 2.3e-6 centred (the perturbed heads' wider
// range); conf <= 4.2e-7 relative, 3.0e-6 centred.
constexpr double kLivelyPts3dTolerance = 2.5e-5, kLivelyConfRelTolerance = 5e-6, kLivelyConfCenteredTolerance = 3e-5;
constexpr double kF16Pts3dTolerance = 3.5e-3, kF16ConfRelTolerance = 1.5e-3;
// Step by step: pts3d measured <= 2.1e-8 relative, 2.5e-8 centred; conf <=
// 4.1e-8 relative, 7.1e-6 centred.
constexpr double kStepPts3dTolerance = 2.5e-7, kStepConfRelTolerance = 5e-7, kStepConfCenteredTolerance = 1e-4;

struct PipelineCase {
  const char* tree;
  int compress;
  const char* weights = "f32";
  int batch = 0;  // --batch (0: the default, 8: all 8 images encoded in one batch)
  // pipeline_tiny, or pipeline_shared_encoder: the same case with a Regist3R
  // checkpoint whose target encoder is DUSt3R's, as in real checkpoints.
  const char* golden = "pipeline_tiny";
  const char* regist3r = "regist3r_tiny/model.pth";
  // pipeline_lively brings its own DUSt3R too.
  const char* dust3r = "dust3r_tiny/model.pth";
  bool shared_encoder() const { return std::string(golden) == "pipeline_shared_encoder"; }
  bool lively() const { return std::string(golden) == "pipeline_lively"; }
  std::string prefix() const { return shared_encoder() ? "SharedEncoder_" : lively() ? "Lively_" : ""; }
};

PipelineCase shared_encoder_case(const char* tree, int compress, int batch = 0) {
  return {tree, compress, "f32", batch, "pipeline_shared_encoder", "pipeline_shared_encoder/regist3r.pth"};
}

// Networks whose pointmaps keep their spread at every depth: no float32
// rounding pattern anywhere, so every view is held to one bound.
PipelineCase lively_case(const char* tree, int compress) {
  return {tree, compress, "f32", 0, "pipeline_lively", "pipeline_lively/regist3r.pth", "pipeline_lively/dust3r.pth"};
}

class PipelineGolden : public ::testing::TestWithParam<PipelineCase> {};

std::string quote(const std::string& s) { return "'" + s + "'"; }

std::string case_key(const PipelineCase& c) { return std::string("224/") + c.tree + "/k" + std::to_string(c.compress) + "/"; }

// How many float32 steps of its coordinates a pointmap's spread spans: its
// mean distance to its centroid over the float spacing at its largest
// coordinate. The random tiny networks shrink the spread at every level (in
// this case about 7e5 steps for the root, 2e4 at depth 1, 500 at depth 2, 12
// at depth 3), until the normalised reference pointmap a child is registered
// from is float32 rounding pattern, which no two implementations share.
double float_steps_of_spread(std::span<const float> xyz) {
  const auto norm = compute_pointmap_normalization(xyz);
  float largest = 0;
  for (float v : xyz) largest = std::max(largest, std::abs(v));
  return double(norm.scale) / double(std::nextafter(largest, INFINITY) - largest);
}

TEST_P(PipelineGolden, MatchesOfficialInference) {
  const auto c = GetParam();
  R3_REQUIRE_GOLDEN(dir, c.golden);
  R3_REQUIRE_GOLDEN(dust3r, c.dust3r);
  R3_REQUIRE_GOLDEN(regist3r, c.regist3r);
  const bool f16 = std::string(c.weights) == "f16";
  const double pts_tol = c.lively() ? kLivelyPts3dTolerance : f16 ? kF16Pts3dTolerance : kPts3dTolerance;
  const std::string key = case_key(c);
  auto out = fs::temp_directory_path() / ("r3_pipe_" + std::string(c.golden) + "_" + std::string(c.tree) +
                                          std::to_string(c.compress) + c.weights + "_b" + std::to_string(c.batch) + "_" +
                                          std::to_string(::getpid()));
  fs::remove_all(out);
  auto info = nlohmann::json::parse(std::ifstream(dir + "/case.json"));
  std::string cmd = r3::test::regist3r_command() + " reconstruct --quiet --size 224 --tree " + c.tree +
                     " --compress " + std::to_string(c.compress) + " --weights " + c.weights + " --dust3r " + quote(dust3r) + " --regist3r " +
                    quote(regist3r) + " --output " + quote(out.string()) +
                    (c.batch ? " --batch " + std::to_string(c.batch) : std::string()) + " --images";
  for (auto& name : info["images"]) cmd += " " + quote(dir + "/" + name.get<std::string>());
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;

  auto scene = SafetensorsFile::open((out / "scene.safetensors").string());
  auto expected = SafetensorsFile::open(dir + "/expected.safetensors");
  auto index = expected.at(key + "index").view<int32_t>();
  auto ref_index = expected.at(key + "ref_index").view<int32_t>();
  auto parent = scene.at("parent").view<int32_t>();
  const size_t n = index.size();
  ASSERT_EQ(parent.size(), n);
  // The reuse really happened: with a shared target encoder Regist3R encodes
  // no image itself (the DUSt3R features of the affinity are its targets);
  // otherwise it encodes every image it registers.
  EXPECT_EQ(scene.metadata.at("target_encoder_shared"), c.shared_encoder() ? "true" : "false");
  EXPECT_EQ(scene.metadata.at("regist3r_target_encodings"), c.shared_encoder() ? "0" : std::to_string(n - 1));
  for (size_t k = 0; k < n; ++k) {
    const int img = index[k];
    const int want = ref_index[k] == img ? -1 : ref_index[k];
    EXPECT_EQ(parent[size_t(img)], want) << "parent of image " << img;
  }
  // pts3d / conf are stored in image order in both files.
  const auto& ep = expected.at(key + "pts3d");
  const auto& ec = expected.at(key + "conf");
  ASSERT_EQ(scene.at("pts3d").shape, ep.shape);
  auto pts = scene.at("pts3d").to_float(), epts = ep.to_float();
  auto conf = scene.at("conf").to_float(), econf = ec.to_float();
  const size_t per = epts.size() / n, per_c = econf.size() / n;
  for (size_t i = 0; i < n; ++i) {
    auto cp = r3::test::compare({pts.data() + i * per, per}, {epts.data() + i * per, per});
    auto cc = r3::test::compare({conf.data() + i * per_c, per_c}, {econf.data() + i * per_c, per_c});
    EXPECT_TRUE(cp.within(pts_tol)) << "pts3d of image " << i << ": " << cp.str();
    // A child's confidence follows its parent's pointmap to the last bit once
    // that pointmap spans few float steps: a one-ulp change of the
    // normalisation mean moves the depth-3 confidence by 1.2e-5 (2.4e-3 of
    // its spread), and every pointmap here differs from the official one by
    // 1-3 ulps, however exact each step is (PipelineSteps checks that).
    // So the bound on the confidence is a function of the parent's spread in
    // float steps (the law above), the same for every case. With f16 weights:
    // relative only (the confidence of random weights is nearly constant, the
    // centred measure says little there).
    const int p = parent[i];
    const double steps = p < 0 ? INFINITY : float_steps_of_spread({epts.data() + size_t(p) * per, per});
    std::printf("[ measured ] image %zu (parent %d, %.3g steps): pts3d %s | conf %s\n", i, p, steps, cp.str().c_str(),
                cc.str().c_str());
    if (c.lively()) {
      EXPECT_TRUE(cc.within(kLivelyConfRelTolerance, kLivelyConfCenteredTolerance)) << "conf of image " << i << ": " << cc.str();
    } else if (f16) {
      EXPECT_TRUE(cc.finite && cc.rel <= kF16ConfRelTolerance) << "conf of image " << i << " (f16 weights): " << cc.str();
    } else {
      const double rel_bound = std::max(kConfRelFloor, kConfRelPerStep / steps);
      const double centered_bound = std::max(kConfCenteredFloor, kConfCenteredPerStep / steps);
      if (std::isfinite(steps))
        std::printf("[ measured ] image %zu conf: rel * steps %.3g, centred * steps %.3g\n", i, cc.rel * steps,
                    cc.rel_centered * steps);
      EXPECT_TRUE(cc.within(rel_bound, centered_bound))
          << "conf of image " << i << " (parent spread " << steps << " float steps; bounds rel " << rel_bound
          << ", centred " << centered_bound << "): " << cc.str();
    }
  }
  fs::remove_all(out);
}

// Every Regist3R step of the official run, fed the official parent outputs
// (pts3d, and conf as c/(1+c), ones for the root), reproduces the official
// child: this holds at every depth, where the end-to-end comparison cannot.
class PipelineSteps : public r3::test::VulkanTest, public ::testing::WithParamInterface<PipelineCase> {};

TEST_P(PipelineSteps, EveryStepFedTheOfficialParentMatches) {
  const auto c = GetParam();
  R3_REQUIRE_GOLDEN(dir, c.golden);
  R3_REQUIRE_GOLDEN(regist3r, c.regist3r);
  const std::string key = case_key(c);
  auto info = nlohmann::json::parse(std::ifstream(dir + "/case.json"));
  std::vector<std::string> paths;
  for (auto& name : info["images"]) paths.push_back(dir + "/" + name.get<std::string>());
  const auto images = load_images(paths, 224, /*consistent_shape=*/true);
  auto expected = SafetensorsFile::open(dir + "/expected.safetensors");
  auto index = expected.at(key + "index").view<int32_t>();
  auto ref_index = expected.at(key + "ref_index").view<int32_t>();
  const auto epts = expected.at(key + "pts3d").to_float(), econf = expected.at(key + "conf").to_float();
  const int n = int(index.size());
  ASSERT_EQ(int(images.size()), n);
  const int64_t H = images[0].height, W = images[0].width, HW = H * W;
  std::vector<int> parent_of(size_t(n), -1);
  for (int k = 0; k < n; ++k)
    if (ref_index[size_t(k)] != index[size_t(k)]) parent_of[size_t(index[size_t(k)])] = ref_index[size_t(k)];

  // One batch: every registered image with its official parent.
  std::vector<float> img_ref, pts_ref, conf_ref, img;
  std::vector<int> children;
  for (int v = 0; v < n; ++v) {
    const int p = parent_of[size_t(v)];
    if (p < 0) continue;
    children.push_back(v);
    img_ref.insert(img_ref.end(), images[size_t(p)].chw.begin(), images[size_t(p)].chw.end());
    img.insert(img.end(), images[size_t(v)].chw.begin(), images[size_t(v)].chw.end());
    pts_ref.insert(pts_ref.end(), epts.begin() + p * HW * 3, epts.begin() + (p + 1) * HW * 3);
    std::vector<float> fed(size_t(HW), 1.0f);  // the root feeds ones
    if (parent_of[size_t(p)] >= 0) fed = confidence_feedback({econf.data() + p * HW, size_t(HW)});
    conf_ref.insert(conf_ref.end(), fed.begin(), fed.end());
  }
  ASSERT_EQ(int(children.size()), n - 1);
  const int64_t B = int64_t(children.size());
  auto model = load_model(regist3r);
  Regist3RNetwork net(ctx(), model.config, model.lookup());
  auto out = net.forward(HostTensor::from_floats({B, 3, H, W}, img_ref), HostTensor::from_floats({B, H, W, 3}, pts_ref),
                         HostTensor::from_floats({B, H, W}, conf_ref), HostTensor::from_floats({B, 3, H, W}, img));
  const auto pts = out.at("pts3d").to_float(), conf = out.at("conf").to_float();
  for (int64_t b = 0; b < B; ++b) {
    const int v = children[size_t(b)];
    auto cp = r3::test::compare({pts.data() + b * HW * 3, size_t(HW * 3)}, {epts.data() + v * HW * 3, size_t(HW * 3)});
    auto cc = r3::test::compare({conf.data() + b * HW, size_t(HW)}, {econf.data() + v * HW, size_t(HW)});
    std::printf("[ measured ] step %d from %d: pts3d %s | conf %s\n", v, parent_of[size_t(v)], cp.str().c_str(),
                cc.str().c_str());
    EXPECT_TRUE(cp.within(c.lively() ? kLivelyPts3dTolerance : kStepPts3dTolerance))
        << "pts3d of image " << v << " from " << parent_of[size_t(v)] << ": " << cp.str();
    EXPECT_TRUE(c.lively() ? cc.within(kLivelyConfRelTolerance, kLivelyConfCenteredTolerance)
                           : cc.within(kStepConfRelTolerance, kStepConfCenteredTolerance))
        << "conf of image " << v << " from " << parent_of[size_t(v)] << ": " << cc.str();
  }
}

INSTANTIATE_TEST_SUITE_P(Trees, PipelineSteps,
                         ::testing::Values(PipelineCase{"MST", 0}, PipelineCase{"MST", 1}, PipelineCase{"SPT", 0},
                                           shared_encoder_case("MST", 0), shared_encoder_case("MST", 1),
                                           lively_case("MST", 0), lively_case("MST", 1), lively_case("SPT", 0)),
                         [](const auto& info) {
                           return info.param.prefix() + info.param.tree +
                                  "_k" + std::to_string(info.param.compress);
                         });

INSTANTIATE_TEST_SUITE_P(Trees, PipelineGolden,
                         ::testing::Values(PipelineCase{"MST", 0}, PipelineCase{"MST", 1}, PipelineCase{"SPT", 0},
                                           PipelineCase{"MST", 0, "f16"},
                                           // Encoder passes, reference sides and registrations split into batches.
                                           PipelineCase{"MST", 0, "f32", 1}, PipelineCase{"SPT", 0, "f32", 3},
                                           // The target encoder shared with DUSt3R, as in real checkpoints.
                                           shared_encoder_case("MST", 0), shared_encoder_case("MST", 1, 2),
                                           // Pointmaps that keep their spread: every depth to one bound.
                                           lively_case("MST", 0), lively_case("MST", 1), lively_case("SPT", 0)),
                         [](const auto& info) {
                           return info.param.prefix() + info.param.tree +
                                  "_k" + std::to_string(info.param.compress) + "_" + info.param.weights +
                                  (info.param.batch ? "_batch" + std::to_string(info.param.batch) : "");
                         });

// Reusing the DUSt3R encoder features for registration (a Regist3R whose
// target encoder is DUSt3R's) gives bit for bit what Regist3R computes when it
// encodes every target itself: the reuse is an optimisation, not an approximation.
class SharedEncoderReuse : public r3::test::VulkanTest {};

TEST_F(SharedEncoderReuse, IsBitIdenticalToEncodingAgain) {
  const PipelineCase c = shared_encoder_case("MST", 0);
  R3_REQUIRE_GOLDEN(dir, c.golden);
  R3_REQUIRE_GOLDEN(dust3r_path, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r_path, c.regist3r);
  auto info = nlohmann::json::parse(std::ifstream(dir + "/case.json"));
  std::vector<std::string> paths;
  for (auto& name : info["images"]) paths.push_back(dir + "/" + name.get<std::string>());
  const LoadedModel d = load_model(dust3r_path), r = load_model(regist3r_path);
  ASSERT_TRUE(same_target_encoder(d.lookup(), r.lookup(), d.config));
  Dust3rNetwork dust3r(ctx(), d.config, d.lookup());
  Regist3RNetwork regist3r(ctx(), r.config, r.lookup());
  ReconstructionOptions opt;
  opt.size = 224;
  opt.batch = 3;  // several batches per level: the reuse crosses batch boundaries
  Progress progress(true);
  opt.shared_target_encoder = true;
  const Reconstruction reused = reconstruct(paths, dust3r, &regist3r, opt, progress);
  opt.shared_target_encoder = false;
  const Reconstruction encoded = reconstruct(paths, dust3r, &regist3r, opt, progress);
  EXPECT_EQ(reused.regist3r_target_encodings, 0);
  EXPECT_EQ(encoded.regist3r_target_encodings, int(paths.size()) - 1);
  ASSERT_EQ(reused.pts3d.size(), encoded.pts3d.size());
  for (size_t i = 0; i < reused.pts3d.size(); ++i) {
    EXPECT_EQ(reused.tree.parent[i], encoded.tree.parent[i]);
    EXPECT_TRUE(same_values(reused.pts3d[i], encoded.pts3d[i])) << "pts3d of image " << i;
    EXPECT_TRUE(same_values(reused.conf[i], encoded.conf[i])) << "conf of image " << i;
  }
}

// Our affinity of the 8 images (our preprocessing, our DUSt3R encoder, our
// normdist) against the official `224/affinity`.
class PipelineAffinity : public r3::test::VulkanTest {};

TEST_F(PipelineAffinity, MatchesOfficial) {
  R3_REQUIRE_GOLDEN(dir, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r_path, "dust3r_tiny/model.pth");
  auto info = nlohmann::json::parse(std::ifstream(dir + "/case.json"));
  std::vector<std::string> paths;
  for (auto& name : info["images"]) paths.push_back(dir + "/" + name.get<std::string>());
  const LoadedModel d = load_model(dust3r_path);
  Dust3rNetwork dust3r(ctx(), d.config, d.lookup());
  ReconstructionOptions opt;
  opt.size = 224;
  Progress progress(true);
  const auto images = load_reconstruction_images(paths, opt, progress);
  const EncodedImages encoded = encode_images(dust3r, images, 3, progress);
  const Eigen::MatrixXd ours = image_affinity(encoded, int(d.config.enc_embed_dim), progress);
  const auto expected = SafetensorsFile::open(dir + "/expected.safetensors");
  const HostTensor& golden = expected.at("224/affinity");
  const int64_t n = int64_t(paths.size());
  ASSERT_EQ(golden.shape, (std::vector<int64_t>{n, n}));
  ASSERT_EQ(ours.rows(), n);
  const auto g = golden.to_float();
  double worst = 0;
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = 0; j < n; ++j) worst = std::max(worst, std::abs(ours(i, j) - double(g[size_t(i * n + j)])));
  std::printf("[ affinity ] largest difference from the official affinity: %.3g\n", worst);
  EXPECT_LT(worst, 1.2e-6);  // measured 1.19e-7 (float32 features, float64 descriptors)
  EXPECT_EQ(select_root(ours), select_root([&] {
              Eigen::MatrixXd a(n, n);
              for (int64_t i = 0; i < n; ++i)
                for (int64_t j = 0; j < n; ++j) a(i, j) = g[size_t(i * n + j)];
              return a;
            }()));
}

// --conf-feedback constant (the paper's ablation): every parent's confidence
// is fed back as ones. Each child of the CLI run is what Regist3R gives for
// its parent's pointmap (from the same run) with ones; with the default
// (aware) feedback, the children of non-root parents differ.
class ConfFeedbackConstant : public r3::test::VulkanTest {};

TEST_F(ConfFeedbackConstant, FeedsOnesForEveryParent) {
  R3_REQUIRE_GOLDEN(dir, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  auto info = nlohmann::json::parse(std::ifstream(dir + "/case.json"));
  std::vector<std::string> paths;
  for (auto& name : info["images"]) paths.push_back(dir + "/" + name.get<std::string>());
  const fs::path base = fs::temp_directory_path() / ("r3_conf_feedback_" + std::to_string(::getpid()));
  fs::remove_all(base);
  fs::create_directories(base);
  std::map<std::string, SafetensorsFile> scenes;
  for (const char* mode : {"aware", "constant"}) {
    std::string cmd = r3::test::regist3r_command() + " reconstruct --quiet --size 224 --weights f32 --conf-feedback " +
                      mode + " --dust3r " + quote(dust3r) + " --regist3r " + quote(regist3r) + " --output " +
                      quote((base / mode).string()) + " --images";
    for (auto& p : paths) cmd += " " + quote(p);
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    scenes.emplace(mode, SafetensorsFile::open((base / mode / "scene.safetensors").string()));
  }
  const SafetensorsFile& constant = scenes.at("constant");
  EXPECT_EQ(constant.metadata.at("conf_feedback"), "constant");
  const auto parent = constant.at("parent").view<int32_t>();
  const auto pts = constant.at("pts3d").to_float(), aware_pts = scenes.at("aware").at("pts3d").to_float();
  const auto images = load_images(paths, 224, /*consistent_shape=*/true);
  const int64_t H = images[0].height, W = images[0].width, HW = H * W;
  auto model = load_model(regist3r);
  Regist3RNetwork net(ctx(), model.config, model.lookup());
  // One batch of every child with its parent from this run and ones (the
  // batch of PipelineSteps: the same kernels).
  std::vector<float> img_ref, pts_ref, img;
  std::vector<size_t> children;
  for (size_t v = 0; v < paths.size(); ++v) {
    const int p = parent[v];
    if (p < 0) continue;
    children.push_back(v);
    img_ref.insert(img_ref.end(), images[size_t(p)].chw.begin(), images[size_t(p)].chw.end());
    img.insert(img.end(), images[v].chw.begin(), images[v].chw.end());
    pts_ref.insert(pts_ref.end(), pts.begin() + p * HW * 3, pts.begin() + (p + 1) * HW * 3);
  }
  const int64_t B = int64_t(children.size());
  auto out = net.forward(HostTensor::from_floats({B, 3, H, W}, img_ref), HostTensor::from_floats({B, H, W, 3}, pts_ref),
                         HostTensor::from_floats({B, H, W}, std::vector<float>(size_t(B * HW), 1.0f)),
                         HostTensor::from_floats({B, 3, H, W}, img));
  const auto fed_ones = out.at("pts3d").to_float();
  int deeper = 0;
  for (int64_t b = 0; b < B; ++b) {
    const size_t v = children[size_t(b)];
    const int p = parent[v];
    auto cmp = r3::test::compare({fed_ones.data() + b * HW * 3, size_t(HW * 3)}, {pts.data() + v * HW * 3, size_t(HW * 3)});
    EXPECT_TRUE(cmp.within(1e-6)) << "image " << v << " from " << p << ": " << cmp.str();
    if (parent[size_t(p)] >= 0) {  // the parent is not the root: aware feeds c/(1+c), not ones
      ++deeper;
      auto moved = r3::test::compare({aware_pts.data() + v * HW * 3, size_t(HW * 3)}, {pts.data() + v * HW * 3, size_t(HW * 3)});
      EXPECT_GT(moved.rel, 1e-6) << "image " << v << ": the same pointmap with aware and constant feedback";
    } else {  // the root feeds ones in both modes
      EXPECT_TRUE(std::equal(aware_pts.begin() + v * HW * 3, aware_pts.begin() + (v + 1) * HW * 3, pts.begin() + v * HW * 3))
          << "child " << v << " of the root differs between the modes";
    }
  }
  EXPECT_GT(deeper, 0) << "no child of a non-root parent: the feedback never mattered";
  fs::remove_all(base);
}

}  // namespace

