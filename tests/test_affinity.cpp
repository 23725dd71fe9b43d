// normdist affinity on synthetic features against a naive reference, and the
// root and trees built from the golden pipeline_tiny affinity.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"
#include "model/checkpoint/safetensors.h"
#include "pipeline/geometry/affinity.h"
#include "pipeline/geometry/registration_tree.h"
#include "tests/support/golden.h"

using namespace r3;

namespace {

// Independent reference: per-token quadrant index, sums and counts per quadrant.
Eigen::MatrixXd reference_affinity(const std::vector<std::vector<float>>& feats, int h, int w, int c,
                                   std::vector<std::vector<double>>* descriptors = nullptr) {
  std::vector<std::vector<double>> desc;
  for (const auto& f : feats) {
    std::vector<double> d(4 * c, 0.0);
    int count[4] = {0, 0, 0, 0};
    for (int t = 0; t < h * w; ++t) {
      const int y = t / w, x = t % w;
      const int q = (y >= h / 2 ? 2 : 0) + (x >= w / 2 ? 1 : 0);
      ++count[q];
      for (int k = 0; k < c; ++k) d[q * c + k] += f[t * c + k];
    }
    double norm = 0;
    for (int q = 0; q < 4; ++q)
      for (int k = 0; k < c; ++k) {
        d[q * c + k] /= count[q];
        norm += d[q * c + k] * d[q * c + k];
      }
    for (double& v : d) v /= std::max(std::sqrt(norm), 1e-12);
    desc.push_back(d);
  }
  if (descriptors) *descriptors = desc;
  const int n = int(feats.size());
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      double s = 0;
      for (size_t k = 0; k < desc[i].size(); ++k) s += desc[i][k] * desc[j][k];
      a(i, j) = s;
    }
  return a;
}

Eigen::MatrixXd golden_affinity(const SafetensorsFile& gold) {
  const HostTensor& t = gold.at("224/affinity");
  const int n = int(t.shape.at(0));
  const auto v = t.to_float();
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) a(i, j) = v[size_t(i) * n + j];
  return a;
}

}  // namespace

TEST(Affinity, MatchesNaiveReference) {
  std::mt19937 rng(5);
  std::normal_distribution<float> g(0.f, 1.f);
  // Odd grids (the floor goes to the top/left halves), a wide and a tall one.
  for (auto [h, w, c] : {std::tuple{5, 7, 6}, std::tuple{14, 14, 16}, std::tuple{3, 9, 4}, std::tuple{8, 3, 5}}) {
    std::vector<std::vector<float>> feats(5, std::vector<float>(size_t(h) * w * c));
    for (auto& f : feats)
      for (size_t k = 0; k < f.size(); ++k) f[k] = g(rng) + 0.3f * float(k % c) + 0.1f * float(k / (size_t(c) * w));
    const Eigen::MatrixXd a = normdist_affinity(feats, h, w, c);
    std::vector<std::vector<double>> ref_desc;
    const Eigen::MatrixXd ref = reference_affinity(feats, h, w, c, &ref_desc);
    // A = F F^T cannot see the quadrant order (TL, TR, BL, BR); the descriptor can.
    for (size_t i = 0; i < feats.size(); ++i) {
      const Eigen::VectorXd d = normdist_descriptor(feats[i].data(), h, w, c);
      ASSERT_EQ(d.size(), Eigen::Index(ref_desc[i].size()));
      for (Eigen::Index k = 0; k < d.size(); ++k) ASSERT_NEAR(d[k], ref_desc[i][k], 1e-12) << "entry " << k;
    }
    EXPECT_LT((a - ref).cwiseAbs().maxCoeff(), 1e-12) << h << "x" << w << "x" << c;
    EXPECT_LT((a - a.transpose()).cwiseAbs().maxCoeff(), 1e-15);
    for (int i = 0; i < 5; ++i) EXPECT_NEAR(a(i, i), 1.0, 1e-12);
  }
  // The quadrant order matters: swapping two quadrants of one image changes its row.
  const int h = 4, w = 4, c = 2;
  std::vector<float> base(h * w * c), swapped(h * w * c);
  for (int t = 0; t < h * w; ++t)
    for (int k = 0; k < c; ++k) {
      const int y = t / w, x = t % w;
      base[t * c + k] = float((y < 2) * 1 + (x < 2) * 2 + k);
      const int ts = ((y + 2) % 4) * w + x;  // top and bottom halves exchanged
      swapped[ts * c + k] = base[t * c + k];
    }
  const Eigen::MatrixXd a = normdist_affinity({base, swapped}, h, w, c);
  EXPECT_LT(a(0, 1), 0.99);
  EXPECT_THROW(normdist_affinity({base}, h, w, 3), Error);
  EXPECT_THROW(normdist_affinity({}, h, w, c), Error);
}

TEST(Affinity, ZeroFeaturesStayFinite) {
  const std::vector<float> zeros(4 * 4 * 3, 0.f);
  const Eigen::MatrixXd a = normdist_affinity({zeros, zeros}, 4, 4, 3);
  EXPECT_TRUE(a.allFinite());
  EXPECT_EQ(a(0, 1), 0.0);
  // One-row grids: the empty top quadrants contribute zeros instead of NaN.
  const std::vector<float> row(1 * 6 * 2, 1.f);
  EXPECT_TRUE(normdist_affinity({row}, 1, 6, 2).allFinite());
}

// The official root and trees from the official affinity. (Our affinity of
// the same images, computed by our encoder, is compared with the official one
// in test_pipeline_golden: PipelineAffinity.)
TEST(Affinity, GoldenPipelineTrees) {
  R3_REQUIRE_GOLDEN(path, "pipeline_tiny/expected.safetensors");
  const auto gold = SafetensorsFile::open(path);
  const Eigen::MatrixXd a = golden_affinity(gold);
  const int n = int(a.rows());
  ASSERT_EQ(n, 8);
  struct Variant {
    const char* key;
    TreeType type;
    int passes;
  };
  for (const Variant& v : {Variant{"224/MST/k0", TreeType::MST, 0}, Variant{"224/MST/k1", TreeType::MST, 1},
                           Variant{"224/SPT/k0", TreeType::SPT, 0}}) {
    SCOPED_TRACE(v.key);
    auto index = gold.at(std::string(v.key) + "/index").view<int32_t>();
    auto ref = gold.at(std::string(v.key) + "/ref_index").view<int32_t>();
    ASSERT_EQ(int(index.size()), n);
    // The root is the entry that lists itself; it must be our argmax of column sums.
    int golden_root = -1;
    for (int i = 0; i < n; ++i)
      if (index[i] == ref[i]) golden_root = index[i];
    EXPECT_EQ(select_root(a), golden_root);
    const RegistrationTree t = build_registration_tree(a, v.type, v.passes);
    const std::vector<int> ours = t.ref_index();
    for (int i = 0; i < n; ++i) EXPECT_EQ(ours[index[i]], ref[i]) << "image " << index[i];
  }
}
