// ASMK retrieval against the official MASt3R Retriever (../shared/golden/asmk_tiny):
// our preprocessing, MASt3R encoder on the device, retrieval head and ASMK
// against the official local features, attention, token indices, score
// matrix, affinity and the trees built from it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <numeric>

#include <nlohmann/json.hpp>

#include "model/checkpoint/safetensors.h"
#include "pipeline/geometry/registration_tree.h"
#include "pipeline/image_retrieval.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

namespace r3 {
namespace {

// Row i's order by descending score (ties by index): the official ranks.
std::vector<int> ranking(const Eigen::MatrixXd& s, int i) {
  std::vector<int> order(size_t(s.cols()));
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return s(i, a) > s(i, b); });
  return order;
}

Eigen::MatrixXd matrix_of(const HostTensor& t) {
  const auto v = t.to_float();
  Eigen::MatrixXd m(t.shape[0], t.shape[1]);
  for (int64_t i = 0; i < t.shape[0]; ++i)
    for (int64_t j = 0; j < t.shape[1]; ++j) m(i, j) = v[size_t(i * t.shape[1] + j)];
  return m;
}

class RetrievalGolden : public test::VulkanTest {};

TEST_F(RetrievalGolden, MatchesOfficialRetriever) {
  R3_REQUIRE_GOLDEN(dir, "asmk_tiny");
  auto info = nlohmann::json::parse(std::ifstream(dir + "/case.json"));
  std::vector<std::string> paths;
  for (auto& name : info["images"]) paths.push_back(dir + "/" + name.get<std::string>());
  // The codebook and backbone are found as the official code finds them.
  RetrievalFiles files;
  files.retrieval = dir + "/" + info["retrieval"].get<std::string>();
  ImageRetrieval retrieval(ctx(), files);
  EXPECT_EQ(retrieval.codebook().size, 64);
  Progress progress(true);
  const RetrievalResult r = retrieval.run(paths, progress);
  const auto expected = SafetensorsFile::open(dir + "/expected.safetensors");

  double worst_feat = 0, worst_attn = 0;
  for (size_t k = 0; k < paths.size(); ++k) {
    const std::string p = std::to_string(k) + "/";
    const HostTensor& idx = expected.at(p + "token_index");
    const auto want_idx = idx.view<int32_t>();
    ASSERT_EQ(r.local[k].token_index.size(), want_idx.size()) << paths[k];
    for (size_t i = 0; i < want_idx.size(); ++i) ASSERT_EQ(r.local[k].token_index[i], want_idx[i]) << paths[k] << " rank " << i;
    const auto& f = r.local[k].features;
    const auto feat = test::compare(std::span<const float>(f.data(), size_t(f.size())),
                                    expected.at(p + "local_features").to_float());
    const auto attn = test::compare(r.local[k].attention, expected.at(p + "attention").to_float());
    EXPECT_TRUE(feat.within(1e-4)) << paths[k] << " local features " << feat.str();
    EXPECT_TRUE(attn.within(1e-4)) << paths[k] << " attention " << attn.str();
    worst_feat = std::max({worst_feat, feat.rel, feat.rel_centered});
    worst_attn = std::max({worst_attn, attn.rel, attn.rel_centered});
  }

  const Eigen::MatrixXd golden_scores = matrix_of(expected.at("scores"));
  const int n = int(paths.size());
  ASSERT_EQ(r.scores.rows(), n);
  ASSERT_EQ(golden_scores.rows(), n);
  const double rel = (r.scores - golden_scores).norm() / golden_scores.norm();
  const double worst_entry = ((r.scores - golden_scores).cwiseAbs().array() /
                              golden_scores.cwiseAbs().array().max(1e-12)).maxCoeff();
  std::printf("[ asmk ] features %.3g, attention %.3g, scores relative %.3g (worst entry %.3g)\n", worst_feat,
              worst_attn, rel, worst_entry);
  EXPECT_LT(rel, 1e-4);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      EXPECT_NEAR(r.scores(i, j), golden_scores(i, j), 1e-4 * std::abs(golden_scores(i, j)) + 1e-7) << i << "," << j;
  for (int i = 0; i < n; ++i) EXPECT_EQ(ranking(r.scores, i), ranking(golden_scores, i)) << "row " << i;

  const Eigen::MatrixXd affinity = asmk_affinity(r.scores);
  const Eigen::MatrixXd golden_affinity = matrix_of(expected.at("affinity"));
  EXPECT_LT((affinity - golden_affinity).cwiseAbs().maxCoeff(), 1e-4);
  for (TreeType type : {TreeType::MST, TreeType::SPT})
    for (int compress : {0, 1}) {
      const auto ours = build_registration_tree(affinity, type, compress, -1, DistancePrecision::Float64);
      const auto theirs = build_registration_tree(golden_affinity, type, compress, -1, DistancePrecision::Float64);
      EXPECT_EQ(ours.root, theirs.root) << tree_type_name(type) << " k" << compress;
      EXPECT_EQ(ours.parent, theirs.parent) << tree_type_name(type) << " k" << compress;
      EXPECT_EQ(ours.levels, theirs.levels) << tree_type_name(type) << " k" << compress;
    }
}

}  // namespace
}  // namespace r3
