// ASMK on the host (pipeline/retrieval) against independent double-precision
// references on odd sizes, the codebook loader's checks, and the retrieval
// head's selection.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <tuple>
#include <filesystem>
#include <fstream>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <unistd.h>

#include "model/retrieval/retrieval_head.h"
#include "pipeline/retrieval/asmk_codebook.h"
#include "pipeline/retrieval/asmk_kernel.h"
#include "pipeline/retrieval/asmk_retrieval.h"
#include "pipeline/retrieval/dot_products.h"
#include "pipeline/retrieval/nearest_centroids.h"
#include "tests/numpy_pickle_fixtures.h"
#include "tests/support/golden.h"

namespace r3 {
namespace {

std::vector<float> gaussian(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> d;
  std::vector<float> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}

// The m nearest centroids in double, by sorting all distances.
std::vector<int32_t> brute_force(const AsmkCodebook& cb, const float* x, int n, int m) {
  std::vector<int32_t> out;
  for (int i = 0; i < n; ++i) {
    std::vector<std::pair<double, int>> d;
    for (int k = 0; k < cb.size; ++k) {
      double s = 0;
      for (int j = 0; j < cb.dim; ++j) {
        const double t = double(x[size_t(i) * size_t(cb.dim) + size_t(j)]) - cb.centroid(k)[j];
        s += t * t;
      }
      d.emplace_back(s, k);
    }
    std::sort(d.begin(), d.end());
    for (int r = 0; r < m; ++r) out.push_back(d[size_t(r)].second);
  }
  return out;
}

TEST(NearestCentroids, MatchesBruteForceOverSeveralBlocksAndThreads) {
  const int K = 2500, D = 37, n = 53, m = 5;  // K spans three GEMM blocks
  const AsmkCodebook cb = make_asmk_codebook(gaussian(size_t(K) * D, 1), K, D);
  const auto x = gaussian(size_t(n) * D, 2);
  const auto want = brute_force(cb, x.data(), n, m);
  EXPECT_EQ(nearest_centroids(cb, x.data(), n, m, 1), want);
  EXPECT_EQ(nearest_centroids(cb, x.data(), n, m, 3), want);
  EXPECT_THROW(nearest_centroids(cb, x.data(), n, K + 1), Error);
}

TEST(AsmkKernel, PacksTheResidualSignsMostSignificantBitFirst) {
  // D = 33: one full word and one bit in the second word's top bit.
  const int D = 33;
  std::vector<float> centroids(size_t(2) * D, 0.f);
  const AsmkCodebook cb = make_asmk_codebook(centroids, 2, D);
  std::vector<float> x(size_t(2) * D, -1.f);
  x[0] = 1;       // dimension 0 -> bit 31 of word 0
  x[31] = 0.5f;   // dimension 31 -> bit 0 of word 0
  x[32] = 2;      // dimension 32 -> bit 31 of word 1
  x[size_t(D) + 0] = 0.5f;  // the second row: cancels dimension 0 to -0.5 + 1 ... summed below
  // Both rows to word 1: the residual is their sum.
  const AggregatedImage a = aggregate_binary(cb, x.data(), 2, {1, 1}, 1);
  ASSERT_EQ(a.words, (std::vector<int32_t>{1}));
  ASSERT_EQ(a.words32, 2);
  // sums: d0 = 1 + 0.5 > 0, d31 = 0.5 - 1 < 0, d32 = 2 - 1 > 0, others -2.
  EXPECT_EQ(a.bits[0], 0x80000000u);
  EXPECT_EQ(a.bits[1], 0x80000000u);
  float s = 0;
  ASSERT_TRUE(asmk_match(a.bits_of(0), a.bits_of(0), 2, 3.f, 0.f, &s));
  EXPECT_EQ(s, 1.f);
}

// The ASMK score matrix computed from its definition, in double, with the
// brute-force assignment: per image the words each descriptor goes to, the
// residual sums' signs, s = 1 - 2 h / (32 ceil(D/32)), s^3 for s >= 0.
Eigen::MatrixXd reference_scores(const AsmkCodebook& cb, const std::vector<LocalFeatureMatrix>& images, int ma_db,
                                 int ma_q) {
  const int D = cb.dim, bits = 32 * ((D + 31) / 32);
  auto signs = [&](const LocalFeatureMatrix& f, int m) {
    const auto ids = brute_force(cb, f.data(), int(f.rows()), m);
    std::map<int, std::vector<double>> sum;
    for (int i = 0; i < int(f.rows()); ++i)
      for (int r = 0; r < m; ++r) {
        auto& v = sum[ids[size_t(i * m + r)]];
        v.resize(size_t(D), 0.0);
        for (int d = 0; d < D; ++d) v[size_t(d)] += double(f(i, d)) - cb.centroid(ids[size_t(i * m + r)])[d];
      }
    std::map<int, std::vector<bool>> out;
    for (auto& [w, v] : sum) {
      std::vector<bool> b(static_cast<size_t>(D));
      for (int d = 0; d < D; ++d) b[size_t(d)] = v[size_t(d)] > 0;
      out[w] = b;
    }
    return out;
  };
  const int n = int(images.size());
  std::vector<std::map<int, std::vector<bool>>> db, q;
  for (auto& f : images) {
    db.push_back(signs(f, ma_db));
    q.push_back(signs(f, ma_q));
  }
  Eigen::MatrixXd s = Eigen::MatrixXd::Zero(n, n);
  for (int a = 0; a < n; ++a)
    for (int b = 0; b < n; ++b) {
      double total = 0;
      for (auto& [w, qb] : q[size_t(a)]) {
        auto it = db[size_t(b)].find(w);
        if (it == db[size_t(b)].end()) continue;
        int h = 0;
        for (int d = 0; d < D; ++d) h += qb[size_t(d)] != it->second[size_t(d)];
        const double sim = 1 - 2.0 * h / bits;
        if (sim >= 0) total += std::pow(sim, 3) / std::sqrt(double(db[size_t(b)].size()));
      }
      s(a, b) = total / std::sqrt(double(q[size_t(a)].size()));
    }
  return s;
}

TEST(AsmkRetrieval, ScoreMatrixMatchesTheDefinition) {
  const int K = 41, D = 45, n_images = 7;
  const AsmkCodebook cb = make_asmk_codebook(gaussian(size_t(K) * D, 3), K, D);
  std::vector<LocalFeatureMatrix> images;
  for (int i = 0; i < n_images; ++i) {
    const int rows = 9 + 3 * i;
    // Images 2k and 2k+1 share a scene: noisy copies of the same descriptors.
    const auto base = gaussian(size_t(rows) * D, 100 + uint32_t(i / 2));
    const auto noise = gaussian(size_t(rows) * D, 200 + uint32_t(i));
    LocalFeatureMatrix f(rows, D);
    for (int r = 0; r < rows; ++r)
      for (int d = 0; d < D; ++d) f(r, d) = base[size_t(r * D + d)] + 0.3f * noise[size_t(r * D + d)];
    images.push_back(f);
  }
  const Eigen::MatrixXd ours = asmk_score_matrix(cb, images);
  const Eigen::MatrixXd want = reference_scores(cb, images, 1, 5);
  EXPECT_LT((ours - want).cwiseAbs().maxCoeff(), 1e-6) << ours << "\n\n" << want;
  // Scene pairs score above unrelated images.
  EXPECT_GT(ours(0, 1), ours(0, 4));
  EXPECT_GT(ours(3, 2), ours(3, 6));
  const Eigen::MatrixXd affinity = asmk_affinity(ours);
  for (int i = 0; i < n_images; ++i) EXPECT_EQ(affinity(i, i), 1.0);
  EXPECT_EQ(affinity(0, 1), ours(0, 1));
}

TEST(AsmkRetrieval, RefusesADimensionMismatch) {
  const AsmkCodebook cb = make_asmk_codebook(gaussian(size_t(8) * 6, 4), 8, 6);
  std::vector<LocalFeatureMatrix> images{LocalFeatureMatrix::Zero(3, 5)};
  try {
    asmk_score_matrix(cb, images);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("dimension 5"), std::string::npos) << e.what();
  }
}

class CodebookFiles : public ::testing::Test {
 protected:
  std::filesystem::path dir = std::filesystem::temp_directory_path() / ("r3_codebook_" + std::to_string(::getpid()));
  void SetUp() override { std::filesystem::create_directories(dir); }
  void TearDown() override { std::filesystem::remove_all(dir); }
  std::string write(const std::string& name, const std::vector<std::byte>& b) {
    const std::string p = (dir / name).string();
    std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
    return p;
  }
  std::string error_of(const std::string& path, int size, int dim) {
    try {
      load_asmk_codebook(path, size, dim);
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  }
};

TEST_F(CodebookFiles, LoadsAndChecksAgainstTheRetrievalCheckpoint) {
  const std::vector<float> c = gaussian(4 * 3, 5);
  const std::string good = write("x_codebook.pkl", test::codebook_pickle(4, 4, 3, c));
  const AsmkCodebook cb = load_asmk_codebook(good, 4, 3);
  EXPECT_EQ(cb.size, 4);
  EXPECT_EQ(cb.centroids, c);
  EXPECT_NE(error_of(good, 8, 3).find("args.nclusters=8"), std::string::npos) << error_of(good, 8, 3);
  EXPECT_NE(error_of(good, 4, 5).find("dimension 3"), std::string::npos) << error_of(good, 4, 5);
  const std::string rows = write("rows.pkl", test::codebook_pickle(5, 4, 3, c));
  EXPECT_NE(error_of(rows, 0, 0).find("params.size is 5"), std::string::npos) << error_of(rows, 0, 0);
  EXPECT_NE(error_of((dir / "absent.pkl").string(), 0, 0).find("not found"), std::string::npos);
  // Truncated files: an error naming the file, never a crash.
  const auto bytes = test::codebook_pickle(4, 4, 3, c);
  for (size_t n : {size_t(0), size_t(1), bytes.size() / 2, bytes.size() - 1}) {
    const std::string p = write("cut.pkl", std::vector<std::byte>(bytes.begin(), bytes.begin() + std::ptrdiff_t(n)));
    EXPECT_NE(error_of(p, 4, 3).find(p), std::string::npos) << n << ": " << error_of(p, 4, 3);
  }
  // A codebook pickle that calls something else is refused before anything runs.
  PickleEmitter e;
  e.proto(4).empty_dict().str("type").global("posix", "system").str("touch pwned").tuple1().reduce().setitem().stop();
  const std::string hostile = write("hostile.pkl", e.bytes);
  EXPECT_NE(error_of(hostile, 0, 0).find("refusing global 'posix.system'"), std::string::npos) << error_of(hostile, 0, 0);
  EXPECT_FALSE(std::filesystem::exists("pwned"));
}

TEST(CodebookPath, IsBesideTheRetrievalCheckpointAsTheOfficialCodeFindsIt) {
  EXPECT_EQ(codebook_path_for("/a/b/MASt3R_ViTLarge_BaseDecoder_512_catmlpdpt_metric_retrieval_trainingfree.pth"),
            "/a/b/MASt3R_ViTLarge_BaseDecoder_512_catmlpdpt_metric_retrieval_codebook.pkl");
  EXPECT_EQ(codebook_path_for("dir/case_retrieval_trainingfree.pth"), "dir/case_retrieval_codebook.pkl");
}

// The head's selection against a direct computation of its formula.
TEST(RetrievalHead, SelectsTheTokensOfLargestAttention) {
  RetrievalHead h;
  h.backbone_dim = 6;
  h.dim = 4;
  h.nfeat = 5;
  h.hdims = {7, 4};
  std::mt19937 rng(7);
  std::normal_distribution<double> g;
  auto mat = [&](int r, int c) {
    Eigen::MatrixXd m(r, c);
    for (int i = 0; i < r; ++i)
      for (int j = 0; j < c; ++j) m(i, j) = g(rng);
    return m;
  };
  h.prewhiten = Whitener{mat(1, 6), mat(6, 6)};
  ProjectorLayer l1{mat(7, 6), mat(7, 1).col(0), true, mat(7, 1).col(0), mat(7, 1).col(0)};
  ProjectorLayer l2{mat(4, 7), mat(4, 1).col(0), false, {}, {}};
  h.projector = {l1, l2};
  h.postwhiten = Whitener{mat(1, 4), mat(4, 4)};
  const int T = 13;
  const auto tokens = gaussian(size_t(T) * 6, 8);
  const LocalFeatures f = select_local_features(h, tokens.data(), T);
  ASSERT_EQ(f.token_index.size(), 5u);
  // Reference: every token through the formulas in double.
  std::vector<double> attn(T);
  std::vector<Eigen::RowVectorXd> post(T);
  for (int t = 0; t < T; ++t) {
    Eigen::RowVectorXd x(6);
    for (int d = 0; d < 6; ++d) x[d] = tokens[size_t(t * 6 + d)];
    x = (x - h.prewhiten->m) * h.prewhiten->p;
    Eigen::RowVectorXd y = x * l1.weight.transpose() + l1.bias.transpose();
    const double mu = y.mean(), var = (y.array() - mu).square().mean();
    y = ((y.array() - mu) / std::sqrt(var + 1e-5)).matrix().cwiseProduct(l1.ln_weight.transpose()) + l1.ln_bias.transpose();
    for (auto& v : y) v = 0.5 * v * (1 + std::erf(v / std::sqrt(2.0)));
    y = y * l2.weight.transpose() + l2.bias.transpose();
    attn[size_t(t)] = y.norm();
    post[size_t(t)] = (y - h.postwhiten->m) * h.postwhiten->p;
  }
  std::vector<int> order(T);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return attn[size_t(a)] > attn[size_t(b)]; });
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(f.token_index[size_t(i)], order[size_t(i)]);
    EXPECT_NEAR(f.attention[size_t(i)], attn[size_t(order[size_t(i)])], 1e-4 * attn[size_t(order[size_t(i)])]);
    for (int d = 0; d < 4; ++d)
      EXPECT_NEAR(f.features(i, d), post[size_t(order[size_t(i)])][d], 1e-4 * (1 + std::abs(post[size_t(order[size_t(i)])][d])));
  }
  h.nfeat = -0.5;  // a fraction of the tokens: int(0.5 * 13) = 6
  EXPECT_EQ(select_local_features(h, tokens.data(), T).token_index.size(), 6u);
}

TEST(RetrievalHead, GoldenCheckpointLoadsAndRefusesAnotherBackboneWidth) {
  R3_REQUIRE_GOLDEN(dir, "asmk_tiny");
  const std::string path = dir + "/case_retrieval_trainingfree.pth";
  const RetrievalHead h = load_retrieval_head(path, 96);
  EXPECT_EQ(h.hdims, (std::vector<int>{160, 112}));
  EXPECT_EQ(h.dim, 112);
  EXPECT_EQ(h.nclusters, 64);
  EXPECT_EQ(h.nfeat, 50);
  EXPECT_TRUE(h.prewhiten && h.postwhiten);
  EXPECT_EQ(h.pretrained, "backbone.pth");
  try {
    load_retrieval_head(path, 128);
    FAIL();
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("prewhiten.m"), std::string::npos) << msg;
    EXPECT_NE(msg.find("dimension mismatch"), std::string::npos) << msg;
  }
}

}  // namespace
}  // namespace r3

namespace r3 {
namespace {

// The dot products (the AVX2 kernel where the CPU has it) against double sums,
// on sizes that leave partial row and centroid tiles and dimension blocks.
TEST(DotProducts, MatchDoubleSumsOnOddSizes) {
  for (auto [n, m, dim] : {std::tuple{1, 1, 1}, std::tuple{7, 19, 37}, std::tuple{13, 33, 600}}) {
    const auto x = gaussian(size_t(n) * size_t(dim), 11), c = gaussian(size_t(m) * size_t(dim), 12);
    std::vector<float> out(size_t(n) * size_t(m), NAN);
    dot_products(x.data(), n, c.data(), m, dim, out.data());
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < m; ++j) {
        double s = 0;
        for (int d = 0; d < dim; ++d) s += double(x[size_t(i * dim + d)]) * c[size_t(j * dim + d)];
        EXPECT_NEAR(out[size_t(i * m + j)], s, 1e-5 * std::sqrt(double(dim)) + 1e-6) << n << "x" << m << "x" << dim;
      }
  }
  std::printf("[ dot ] AVX2+FMA kernel: %s\n", dot_products_vectorised() ? "yes" : "no (Eigen)");
}

}  // namespace
}  // namespace r3
