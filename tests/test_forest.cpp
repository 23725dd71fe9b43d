// The hierarchical registration forest (registration_forest.h) against
// independent references: brute force over every parent assignment for the
// minimum forest weight, Floyd-Warshall for the shortest-path forest, the tree
// builder for one root, and per-tree depth compression for the forest's.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

#include "core/error.h"
#include "pipeline/geometry/registration_forest.h"
#include "pipeline/geometry/registration_tree.h"

using namespace r3;

namespace {

Eigen::MatrixXd random_affinity(int n, std::mt19937& rng, bool symmetric = true) {
  std::uniform_real_distribution<double> u(0.2, 0.95);
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) a(i, j) = i == j ? 1.0 : u(rng);
  if (symmetric) a = (0.5 * (a + a.transpose())).eval();
  return a;
}

std::vector<int> random_roots(int n, int count, std::mt19937& rng) {
  std::vector<int> all(static_cast<size_t>(n));
  std::iota(all.begin(), all.end(), 0);
  std::shuffle(all.begin(), all.end(), rng);
  return {all.begin(), all.begin() + count};
}

// MST edge weight of {i, j}: the smaller directed float32 distance.
double edge_weight(const Eigen::MatrixXd& d, int i, int j) { return std::min(d(i, j), d(j, i)); }

double forest_weight(const std::vector<int>& parent, const Eigen::MatrixXd& d) {
  double w = 0;
  for (size_t i = 0; i < parent.size(); ++i)
    if (parent[i] >= 0) w += edge_weight(d, int(i), parent[i]);
  return w;
}

// The root a parent array leads to from i, or -1 on a cycle.
int root_of(const std::vector<int>& parent, int i) {
  for (size_t steps = 0; steps <= parent.size(); ++steps) {
    if (parent[size_t(i)] < 0) return i;
    i = parent[size_t(i)];
  }
  return -1;
}

// The smallest weight of any forest in which every non-root has a parent and
// reaches a root: every parent assignment enumerated.
double brute_force_min_forest(const Eigen::MatrixXd& d, const std::vector<int>& roots) {
  const int n = int(d.rows());
  std::vector<int> free;
  for (int i = 0; i < n; ++i)
    if (std::find(roots.begin(), roots.end(), i) == roots.end()) free.push_back(i);
  std::vector<int> parent(size_t(n), -1), choice(free.size(), 0);
  double best = INFINITY;
  while (true) {
    for (size_t f = 0; f < free.size(); ++f) {
      int p = choice[f];
      if (p >= free[f]) ++p;  // any node but itself
      parent[size_t(free[f])] = p;
    }
    bool ok = true;
    for (int v : free) ok = ok && root_of(parent, v) >= 0;
    if (ok) best = std::min(best, forest_weight(parent, d));
    size_t f = 0;
    while (f < free.size() && ++choice[f] == n - 1) choice[f++] = 0;
    if (f == free.size()) break;
  }
  return best;
}

void expect_valid_forest(const RegistrationForest& f, const std::vector<int>& roots, int n) {
  ASSERT_EQ(f.size(), n);
  EXPECT_EQ(f.roots, roots);
  ASSERT_FALSE(f.levels.empty());
  EXPECT_EQ(f.levels[0], roots);
  std::vector<int> seen;
  for (size_t d = 0; d < f.levels.size(); ++d)
    for (int v : f.levels[d]) {
      EXPECT_EQ(f.depth[size_t(v)], int(d));
      seen.push_back(v);
    }
  std::sort(seen.begin(), seen.end());
  std::vector<int> all(static_cast<size_t>(n));
  std::iota(all.begin(), all.end(), 0);
  EXPECT_EQ(seen, all) << "levels must list every image once";
  for (int v = 0; v < n; ++v) {
    const bool is_root = std::find(roots.begin(), roots.end(), v) != roots.end();
    if (is_root) {
      EXPECT_EQ(f.parent[size_t(v)], -1);
      EXPECT_EQ(f.tree_root[size_t(v)], v);
      continue;
    }
    const int p = f.parent[size_t(v)];
    ASSERT_GE(p, 0) << "node " << v << " has no parent";
    EXPECT_EQ(f.depth[size_t(v)], f.depth[size_t(p)] + 1);
    // Exactly one keyframe: the one its parent chain reaches.
    EXPECT_EQ(f.tree_root[size_t(v)], root_of(f.parent, v));
    EXPECT_EQ(f.tree_root[size_t(v)], f.tree_root[size_t(p)]);
    const auto& sib = f.children[size_t(p)];
    EXPECT_EQ(std::count(sib.begin(), sib.end(), v), 1);
  }
}

void expect_same_structure(const RegistrationForest& f, const RegistrationTree& t) {
  EXPECT_EQ(f.parent, t.parent);
  EXPECT_EQ(f.depth, t.depth);
  EXPECT_EQ(f.children, t.children);
  EXPECT_EQ(f.levels, t.levels);
}

}  // namespace

TEST(RegistrationForest, MinimumWeightAmongForestsWithThoseRoots) {
  std::mt19937 rng(17);
  for (int trial = 0; trial < 24; ++trial) {
    const int n = 5 + trial % 3;  // 5..7: 4^4 .. 6^6 parent assignments
    const int r = 1 + trial % 3;
    const auto a = random_affinity(n, rng, /*symmetric=*/trial % 2 == 0);
    const auto roots = random_roots(n, r, rng);
    const auto f = build_registration_forest(a, roots, TreeType::MST, 0);
    expect_valid_forest(f, roots, n);
    const auto d = registration_distances(a, DistancePrecision::Float32);
    EXPECT_NEAR(forest_weight(f.parent, d), brute_force_min_forest(d, roots), 1e-12) << "trial " << trial;
  }
}

TEST(RegistrationForest, ShortestPathForestReachesTheNearestKeyframe) {
  // Floyd-Warshall from a virtual source joined to every root at 0 (negative
  // distances as 0, as the official Dijkstra): each node's path through its
  // parent is that shortest distance.
  std::mt19937 rng(5);
  for (int trial = 0; trial < 12; ++trial) {
    const int n = 9 + trial % 4;
    const auto a = random_affinity(n, rng, trial % 2 == 0);
    const auto roots = random_roots(n, 1 + trial % 4, rng);
    const auto f = build_registration_forest(a, roots, TreeType::SPT, 0, DistancePrecision::Float64);
    expect_valid_forest(f, roots, n);
    Eigen::MatrixXd d = registration_distances(a, DistancePrecision::Float64).cwiseMax(0.0);
    Eigen::MatrixXd sp = d;
    for (int i = 0; i < n; ++i) sp(i, i) = 0;
    for (int k = 0; k < n; ++k)
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) sp(i, j) = std::min(sp(i, j), sp(i, k) + sp(k, j));
    for (int v = 0; v < n; ++v) {
      double best = INFINITY;
      for (int r : roots) best = std::min(best, sp(r, v));
      double along = 0;
      for (int x = v; f.parent[size_t(x)] >= 0; x = f.parent[size_t(x)]) along += d(f.parent[size_t(x)], x);
      EXPECT_NEAR(along, best, 1e-12) << "node " << v << ", trial " << trial;
    }
  }
}

TEST(RegistrationForest, OneRootIsTheRegistrationTree) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 3 + 2 * trial;  // odd sizes up to 41
    const auto a = random_affinity(n, rng, trial % 3 != 0);
    const int root = int(rng() % unsigned(n));
    for (TreeType type : {TreeType::MST, TreeType::SPT})
      for (int k = 0; k <= 3; ++k) {
        SCOPED_TRACE("trial " + std::to_string(trial) + " " + tree_type_name(type) + " k" + std::to_string(k));
        const auto t = build_registration_tree(a, type, k, root);
        const auto f = build_registration_forest(a, {root}, type, k);
        expect_same_structure(f, t);
        expect_same_structure(forest_from_tree(t), t);
      }
  }
}

TEST(RegistrationForest, CompressionActsInsideEveryTree) {
  // Reference: each tree extracted on its own (local indices in ascending
  // order keep the child order) and compressed by compress_depth.
  std::mt19937 rng(11);
  for (int trial = 0; trial < 10; ++trial) {
    const int n = 30 + trial;
    // A chain-like affinity (neighbours in index order are close) gives deep trees.
    Eigen::MatrixXd a(n, n);
    std::uniform_real_distribution<double> u(0, 0.05);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) a(i, j) = 1.0 - 0.03 * std::abs(i - j) - u(rng);
    a = (0.5 * (a + a.transpose())).eval();
    const auto roots = random_roots(n, 2 + trial % 3, rng);
    const auto plain = build_registration_forest(a, roots, TreeType::MST, 0);
    for (int passes = 1; passes <= 3; ++passes) {
      const auto f = build_registration_forest(a, roots, TreeType::MST, passes);
      expect_valid_forest(f, roots, n);
      for (int r : roots) {
        std::vector<int> ids;
        for (int v = 0; v < n; ++v)
          if (plain.tree_root[size_t(v)] == r) ids.push_back(v);
        std::vector<int> local_parent;
        for (int v : ids) {
          const int p = plain.parent[size_t(v)];
          local_parent.push_back(p < 0 ? -1 : int(std::find(ids.begin(), ids.end(), p) - ids.begin()));
        }
        RegistrationTree t = tree_from_parents(local_parent);
        for (int k = 0; k < passes; ++k) compress_depth(t);
        for (size_t j = 0; j < ids.size(); ++j) {
          const int v = ids[j];
          EXPECT_EQ(f.tree_root[size_t(v)], r);
          EXPECT_EQ(f.depth[size_t(v)], t.depth[j]);
          EXPECT_EQ(f.parent[size_t(v)], t.parent[j] < 0 ? -1 : ids[size_t(t.parent[j])]);
          std::vector<int> children;
          for (int c : t.children[j]) children.push_back(ids[size_t(c)]);
          EXPECT_EQ(f.children[size_t(v)], children);
        }
      }
    }
  }
}

TEST(RegistrationForest, TiesAndZeroDistancesKeepOneSpanningForest) {
  // Identical images (affinity 1, distance 0, and slightly above 1: negative)
  // must neither drop an image nor join two keyframes.
  for (TreeType type : {TreeType::MST, TreeType::SPT}) {
    Eigen::MatrixXd a = Eigen::MatrixXd::Constant(9, 9, 1.0);
    a(2, 5) = a(5, 2) = 1.0 + 1e-6;
    const std::vector<int> roots{4, 0, 7};
    const auto f = build_registration_forest(a, roots, type, 2);
    expect_valid_forest(f, roots, 9);
    const auto g = build_registration_forest(Eigen::MatrixXd::Constant(4, 4, NAN), {1, 2}, type, 0);
    expect_valid_forest(g, {1, 2}, 4);
  }
}

TEST(RegistrationForest, EveryImageAKeyframe) {
  std::mt19937 rng(2);
  const auto a = random_affinity(6, rng);
  const auto f = build_registration_forest(a, {5, 4, 3, 2, 1, 0}, TreeType::MST, 1);
  expect_valid_forest(f, {5, 4, 3, 2, 1, 0}, 6);
  EXPECT_EQ(f.levels.size(), 1u);
}

TEST(RegistrationForest, RejectsBadRoots) {
  std::mt19937 rng(1);
  const auto a = random_affinity(5, rng);
  EXPECT_THROW(build_registration_forest(a, {}, TreeType::MST, 0), Error);
  EXPECT_THROW(build_registration_forest(a, {1, 1}, TreeType::MST, 0), Error);
  EXPECT_THROW(build_registration_forest(a, {5}, TreeType::MST, 0), Error);
  EXPECT_THROW(build_registration_forest(a, {0}, TreeType::MST, -1), Error);
  EXPECT_THROW(build_registration_forest(Eigen::MatrixXd(2, 3), {0}, TreeType::MST, 0), Error);
  EXPECT_THROW(forest_from_parents({-1, 2, 1}, {0}, {0, 1, 2}), Error);  // a cycle
}
