// FasterPAM (k_medoids.h) against brute force: on every random instance the
// result is a swap-local optimum (no single medoid/non-medoid exchange lowers
// the loss, checked exhaustively), on well-separated clusters it is the global
// optimum over all k-subsets, and it is deterministic given the seed.
#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>
#include <random>

#include "core/error.h"
#include "pipeline/geometry/k_medoids.h"

using namespace r3;

namespace {

Eigen::MatrixXd distances_of(const std::vector<Eigen::Vector2d>& pts) {
  const int n = int(pts.size());
  Eigen::MatrixXd d(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) d(i, j) = (pts[size_t(i)] - pts[size_t(j)]).norm();
  return d;
}

double brute_force_best(const Eigen::MatrixXd& d, int k) {
  const int n = int(d.rows());
  std::vector<char> pick(size_t(n), 0);
  std::fill(pick.begin(), pick.begin() + k, 1);
  double best = INFINITY;
  do {
    std::vector<int> m;
    for (int i = 0; i < n; ++i)
      if (pick[size_t(i)]) m.push_back(i);
    best = std::min(best, k_medoids_loss(d, m));
  } while (std::prev_permutation(pick.begin(), pick.end()));
  return best;
}

}  // namespace

TEST(KMedoids, SwapLocalOptimumOnRandomInstances) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 11 + trial, k = 2 + trial % 4;
    Eigen::MatrixXd d(n, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) d(i, j) = i == j ? 0.0 : u(rng);  // not even symmetric
    const KMedoids r = faster_pam(d, k, {uint64_t(trial)});
    ASSERT_EQ(r.medoids.size(), size_t(k));
    std::vector<int> sorted = r.medoids;
    std::sort(sorted.begin(), sorted.end());
    EXPECT_EQ(std::unique(sorted.begin(), sorted.end()), sorted.end()) << "medoids must be distinct";
    EXPECT_NEAR(r.loss, k_medoids_loss(d, r.medoids), 1e-12);
    for (int i = 0; i < k; ++i)
      for (int c = 0; c < n; ++c) {
        if (std::find(r.medoids.begin(), r.medoids.end(), c) != r.medoids.end()) continue;
        auto swapped = r.medoids;
        swapped[size_t(i)] = c;
        EXPECT_GE(k_medoids_loss(d, swapped), r.loss - 1e-9) << "swap " << i << " -> " << c << ", trial " << trial;
      }
    for (int o = 0; o < n; ++o) {
      const double mine = d(o, r.medoids[size_t(r.assignment[size_t(o)])]);
      for (int m : r.medoids) EXPECT_LE(mine, d(o, m));
    }
  }
}

TEST(KMedoids, FindsTheGlobalOptimumOfSeparatedClusters) {
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 0.3);
  const std::vector<Eigen::Vector2d> centres{{0, 0}, {10, 0}, {0, 10}, {10, 10}};
  for (int trial = 0; trial < 5; ++trial) {
    std::vector<Eigen::Vector2d> pts;
    for (int c = 0; c < 4; ++c)
      for (int p = 0; p < 3 + (c + trial) % 3; ++p) pts.push_back(centres[size_t(c)] + Eigen::Vector2d(g(rng), g(rng)));
    const auto d = distances_of(pts);
    const KMedoids r = faster_pam(d, 4, {uint64_t(100 + trial)});
    EXPECT_NEAR(r.loss, brute_force_best(d, 4), 1e-12) << "trial " << trial;
    std::vector<int> clusters;
    for (int m : r.medoids) clusters.push_back(int(std::round(pts[size_t(m)].x() / 10) * 2 + std::round(pts[size_t(m)].y() / 10)));
    std::sort(clusters.begin(), clusters.end());
    EXPECT_EQ(clusters, (std::vector<int>{0, 1, 2, 3})) << "one medoid per cluster";
  }
}

TEST(KMedoids, OneMedoidIsTheSmallestColumnSum) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(0, 1);
  Eigen::MatrixXd d(13, 13);
  for (int i = 0; i < 13; ++i)
    for (int j = 0; j < 13; ++j) d(i, j) = u(rng);
  Eigen::Index best;
  d.colwise().sum().minCoeff(&best);
  for (uint64_t seed : {0u, 1u, 2u}) EXPECT_EQ(faster_pam(d, 1, {seed}).medoids, std::vector<int>{int(best)});
}

TEST(KMedoids, DeterministicGivenTheSeed) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(0, 1);
  Eigen::MatrixXd d(40, 40);
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) d(i, j) = u(rng);
  const auto a = faster_pam(d, 5, {42}), b = faster_pam(d, 5, {42});
  EXPECT_EQ(a.medoids, b.medoids);
  EXPECT_EQ(a.swaps, b.swaps);
  EXPECT_EQ(faster_pam(d, 40, {1}).loss, k_medoids_loss(d, faster_pam(d, 40, {1}).medoids));
}

TEST(KMedoids, RejectsBadInput) {
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(4, 4);
  EXPECT_THROW(faster_pam(d, 0), Error);
  EXPECT_THROW(faster_pam(d, 5), Error);
  EXPECT_THROW(faster_pam(Eigen::MatrixXd(3, 4), 1), Error);
  d(1, 2) = NAN;
  EXPECT_THROW(faster_pam(d, 2), Error);
}
