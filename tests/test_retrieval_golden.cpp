// ASMK retrieval against the official MASt3R Retriever (../shared/golden/asmk_tiny):
// our preprocessing, MASt3R encoder on the device, retrieval head and ASMK
// against the official local features, attention, token indices, score
// matrix, affinity and the trees built from it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <numeric>
#include <set>

#include <nlohmann/json.hpp>

#include "model/checkpoint/safetensors.h"
#include "pipeline/geometry/registration_tree.h"
#include "pipeline/image_retrieval.h"
#include "pipeline/retrieval/asmk_kernel.h"
#include "pipeline/retrieval/nearest_centroids.h"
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

// ASMK alone, on the official local features and centroids: the score matrix
// within float rounding and every row's ranking identical.
TEST(AsmkGolden, OfficialFeaturesGiveTheOfficialScores) {
  R3_REQUIRE_GOLDEN(dir, "asmk_tiny");
  const auto expected = SafetensorsFile::open(dir + "/expected.safetensors");
  const AsmkCodebook cb = load_asmk_codebook(dir + "/case_retrieval_codebook.pkl", 64, 112);
  const auto centroids = expected.at("centroids").to_float();
  EXPECT_EQ(cb.centroids, centroids);
  std::vector<LocalFeatureMatrix> features;
  for (int k = 0; k < 10; ++k) {
    const HostTensor& t = expected.at(std::to_string(k) + "/local_features");
    const auto v = t.to_float();
    features.push_back(Eigen::Map<const LocalFeatureMatrix>(v.data(), t.shape[0], t.shape[1]));
  }
  const Eigen::MatrixXd ours = asmk_score_matrix(cb, features);
  const Eigen::MatrixXd golden = matrix_of(expected.at("scores"));
  const double rel = (ours - golden).norm() / golden.norm();
  std::printf("[ asmk ] on the official features: scores relative %.3g\n", rel);
  EXPECT_LT(rel, 1e-6);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(ranking(ours, i), ranking(golden, i)) << "row " << i;
  // The affinity and the trees built from it.
  const Eigen::MatrixXd affinity = asmk_affinity(ours);
  const Eigen::MatrixXd golden_affinity = matrix_of(expected.at("affinity"));
  EXPECT_LT((affinity - golden_affinity).cwiseAbs().maxCoeff(), 1e-7);
  for (TreeType type : {TreeType::MST, TreeType::SPT})
    for (int compress : {0, 1}) {
      const auto a = build_registration_tree(affinity, type, compress, -1, DistancePrecision::Float64);
      const auto b = build_registration_tree(golden_affinity, type, compress, -1, DistancePrecision::Float64);
      EXPECT_EQ(a.root, b.root) << tree_type_name(type) << " k" << compress;
      EXPECT_EQ(a.parent, b.parent) << tree_type_name(type) << " k" << compress;
      EXPECT_EQ(a.levels, b.levels) << tree_type_name(type) << " k" << compress;
    }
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

  // Quantisation and binarisation of our features against the official ones.
  // The tiny codebook was trained on these very features, so some database
  // words hold exactly the descriptors their centroid is the mean of: their
  // residual sum is zero in exact arithmetic and its signs are float32
  // rounding noise (in the official run as here). Those words are the only
  // ones allowed to differ; every other bit, and every assignment, must match.
  const AsmkCodebook& cb = retrieval.codebook();
  int degenerate_words = 0, compared_words = 0;
  for (size_t k = 0; k < paths.size(); ++k) {
    const auto official = expected.at(std::to_string(k) + "/local_features").to_float();
    const auto& ours = r.local[k].features;
    const int n = int(ours.rows());
    const auto want = nearest_centroids(cb, official.data(), n, 5);
    const auto got = nearest_centroids(cb, ours.data(), n, 5);
    for (int i = 0; i < n; ++i) {
      EXPECT_EQ(got[size_t(i) * 5], want[size_t(i) * 5]) << paths[k] << " feature " << i;
      std::set<int> a(want.begin() + i * 5, want.begin() + i * 5 + 5), b(got.begin() + i * 5, got.begin() + i * 5 + 5);
      EXPECT_EQ(a, b) << paths[k] << " feature " << i;
    }
    for (int m : {1, 5}) {
      std::vector<int32_t> assign;
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < m; ++j) assign.push_back(want[size_t(i * 5 + j)]);
      const AggregatedImage theirs = aggregate_binary(cb, official.data(), n, assign, m);
      const AggregatedImage mine = aggregate_binary(cb, ours.data(), n, assign, m);
      ASSERT_EQ(mine.words, theirs.words);
      for (size_t w = 0; w < theirs.words.size(); ++w) {
        // The official residual of this word, in double.
        double largest = 0;
        for (int d = 0; d < cb.dim; ++d) {
          double v = 0;
          for (int i = 0; i < n; ++i)
            for (int j = 0; j < m; ++j)
              if (assign[size_t(i * m + j)] == theirs.words[w]) v += double(official[size_t(i * cb.dim + d)]) - cb.centroid(theirs.words[w])[d];
          largest = std::max(largest, std::abs(v));
        }
        if (largest < 1e-5) {
          ++degenerate_words;
          continue;
        }
        ++compared_words;
        for (int q = 0; q < theirs.words32; ++q)
          EXPECT_EQ(mine.bits_of(w)[q], theirs.bits_of(w)[q]) << paths[k] << " word " << theirs.words[w] << " ma " << m;
      }
    }
  }
  std::printf("[ asmk ] %d aggregated words bit-identical, %d degenerate (zero residual) words skipped\n",
              compared_words, degenerate_words);
  EXPECT_LE(degenerate_words, 16);  // measured: 13, all on the database side (multiple assignment 1)

  const Eigen::MatrixXd golden_scores = matrix_of(expected.at("scores"));
  const int n = int(paths.size());
  ASSERT_EQ(r.scores.rows(), n);
  ASSERT_EQ(golden_scores.rows(), n);
  const double rel = (r.scores - golden_scores).norm() / golden_scores.norm();
  const double worst_entry = ((r.scores - golden_scores).cwiseAbs().array() /
                              golden_scores.cwiseAbs().array().max(1e-12)).maxCoeff();
  std::printf("[ asmk ] features %.3g, attention %.3g, scores relative %.3g (worst entry %.3g)\n", worst_feat,
              worst_attn, rel, worst_entry);
  // The end-to-end scores inherit the degenerate words' noise (measured: 2.4e-2
  // relative), so they are reported, not held to 1e-4; the parity of the
  // scores and trees is asserted from the official features above
  // (AsmkGolden) and every step before the binarisation here.
  EXPECT_LT(rel, 0.1);
  const Eigen::MatrixXd affinity = asmk_affinity(r.scores);
  for (int i = 0; i < n; ++i) EXPECT_EQ(affinity(i, i), 1.0);
}

}  // namespace
}  // namespace r3
