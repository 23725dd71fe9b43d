// Registration tree: golden/trees (the official build_tree on random affinities)
// must match exactly; beyond the official, duplicates, ties and tiny sizes must
// still give one spanning tree.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <numeric>
#include <random>
#include <set>

#include "core/error.h"
#include "model/checkpoint/safetensors.h"
#include "pipeline/geometry/registration_tree.h"
#include "tests/support/golden.h"

using namespace r3;

namespace {

Eigen::MatrixXd to_matrix(const HostTensor& t) {
  const auto v = t.to_float();
  const int n = static_cast<int>(t.shape.at(0));
  Eigen::MatrixXd m(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) m(i, j) = v[size_t(i) * n + j];
  return m;
}

std::vector<int> to_ints(const HostTensor& t) {
  auto v = t.view<int32_t>();
  return {v.begin(), v.end()};
}

// Structural invariants every tree must satisfy.
void expect_valid_tree(const RegistrationTree& t, int n) {
  ASSERT_EQ(t.size(), n);
  ASSERT_EQ(t.depth.size(), size_t(n));
  EXPECT_EQ(t.parent[t.root], -1);
  EXPECT_EQ(t.depth[t.root], 0);
  std::vector<int> seen;
  for (size_t d = 0; d < t.levels.size(); ++d)
    for (int v : t.levels[d]) {
      EXPECT_EQ(t.depth[v], int(d));
      seen.push_back(v);
    }
  std::sort(seen.begin(), seen.end());
  std::vector<int> all(n);
  std::iota(all.begin(), all.end(), 0);
  EXPECT_EQ(seen, all) << "levels must list every image once";
  for (int v = 0; v < n; ++v)
    if (v != t.root) {
      ASSERT_GE(t.parent[v], 0);
      EXPECT_EQ(t.depth[v], t.depth[t.parent[v]] + 1);
      const auto& sib = t.children[t.parent[v]];
      EXPECT_EQ(std::count(sib.begin(), sib.end(), v), 1);
    }
}

double tree_weight(const RegistrationTree& t, const Eigen::MatrixXd& a) {
  double w = 0;
  for (int v = 0; v < t.size(); ++v)
    if (v != t.root) w += std::min(1 - a(v, t.parent[v]), 1 - a(t.parent[v], v));
  return w;
}

// Prim on min-symmetrised distances, every entry a valid edge: the reference MST weight.
double prim_weight(const Eigen::MatrixXd& a) {
  const int n = int(a.rows());
  std::vector<double> best(n, INFINITY);
  std::vector<bool> in(n, false);
  best[0] = 0;
  double total = 0;
  for (int it = 0; it < n; ++it) {
    int u = -1;
    for (int v = 0; v < n; ++v)
      if (!in[v] && (u < 0 || best[v] < best[u])) u = v;
    in[u] = true;
    total += best[u];
    for (int v = 0; v < n; ++v)
      if (!in[v]) best[v] = std::min(best[v], std::min(1 - a(u, v), 1 - a(v, u)));
  }
  return total;
}

Eigen::MatrixXd random_affinity(int n, unsigned seed, bool symmetric = true) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.05, 0.95);
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) a(i, j) = i == j ? 1.0 : u(rng);
  if (symmetric) a = (0.5 * (a + a.transpose())).eval();
  return a;
}

}  // namespace

TEST(RegistrationTree, GoldenTrees) {
  R3_REQUIRE_GOLDEN(path, "trees/expected.safetensors");
  const auto gold = SafetensorsFile::open(path);
  int cases = 0;
  for (int i = 0; gold.has(std::to_string(i) + "/affinity"); ++i, ++cases) {
    const std::string c = std::to_string(i);
    const Eigen::MatrixXd a = to_matrix(gold.at(c + "/affinity"));
    const int n = int(a.rows());
    const int root = gold.at(c + "/root").view<int32_t>()[0];
    EXPECT_EQ(select_root(a), root) << "case " << c;
    for (TreeType type : {TreeType::MST, TreeType::SPT})
      for (int k = 0; k <= 3; ++k) {
        const std::string key = c + "/" + tree_type_name(type) + "/k" + std::to_string(k);
        SCOPED_TRACE(key + " (n=" + std::to_string(n) + ")");
        const RegistrationTree t = build_registration_tree(a, type, k);
        expect_valid_tree(t, n);
        EXPECT_EQ(t.root, root);
        EXPECT_EQ(t.parent, to_ints(gold.at(key + "/parent")));
        EXPECT_EQ(t.depth, to_ints(gold.at(key + "/depth")));
      }
  }
  EXPECT_GE(cases, 5);
}

TEST(RegistrationTree, MstIsMinimalAndSpans) {
  for (unsigned seed = 1; seed <= 20; ++seed) {
    const int n = 3 + int(seed % 17);
    const Eigen::MatrixXd a = random_affinity(n, seed, seed % 2 == 0);
    const RegistrationTree t = build_registration_tree(a, TreeType::MST, 0, -1, DistancePrecision::Float64);
    expect_valid_tree(t, n);
    EXPECT_NEAR(tree_weight(t, a), prim_weight(a), 1e-12) << "seed " << seed;
    for (int v = 0; v < n; ++v) {
      const auto& ch = t.children[v];
      EXPECT_TRUE(std::is_sorted(ch.begin(), ch.end())) << "children ordered by index before compression";
    }
  }
}

TEST(RegistrationTree, SptGivesShortestPaths) {
  for (unsigned seed = 1; seed <= 10; ++seed) {
    const int n = 4 + int(seed);
    const Eigen::MatrixXd a = random_affinity(n, 100 + seed, false);
    const RegistrationTree t = build_registration_tree(a, TreeType::SPT, 0, 0, DistancePrecision::Float64);
    expect_valid_tree(t, n);
    // Bellman-Ford reference on the directed distances.
    std::vector<double> ref(n, INFINITY);
    ref[0] = 0;
    for (int it = 0; it < n; ++it)
      for (int u = 0; u < n; ++u)
        for (int v = 0; v < n; ++v)
          if (u != v) ref[v] = std::min(ref[v], ref[u] + 1 - a(u, v));
    for (int v = 0; v < n; ++v) {
      double len = 0;
      for (int x = v; x != 0; x = t.parent[x]) len += 1 - a(t.parent[x], x);
      EXPECT_NEAR(len, ref[v], 1e-12) << "seed " << seed << " node " << v;
    }
  }
}

TEST(RegistrationTree, CompressionHalvesDepths) {
  // A chain 0-1-2-...-9 (each image only similar to its neighbours).
  const int n = 10;
  Eigen::MatrixXd a = Eigen::MatrixXd::Constant(n, n, 0.1);
  for (int i = 0; i < n; ++i) {
    a(i, i) = 1;
    if (i + 1 < n) a(i, i + 1) = a(i + 1, i) = 0.9;
  }
  const RegistrationTree t0 = build_registration_tree(a, TreeType::MST, 0, 0);
  for (int v = 0; v < n; ++v) EXPECT_EQ(t0.depth[v], v);
  RegistrationTree t = t0;
  for (int pass = 1; pass <= 4; ++pass) {
    const std::vector<int> before = t.depth;
    compress_depth(t);
    expect_valid_tree(t, n);
    for (int v = 0; v < n; ++v) EXPECT_EQ(t.depth[v], (before[v] + 1) / 2) << "pass " << pass << " node " << v;
    EXPECT_EQ(t.children[0].front(), 1) << "the root's first child never changes";
  }
  // One pass on the chain: 2 -> root (appended after 1), 4 -> 2 (its grandparent), ...
  RegistrationTree t1 = build_registration_tree(a, TreeType::MST, 1, 0);
  EXPECT_EQ(t1.children[0], (std::vector<int>{1, 2}));
  EXPECT_EQ(t1.children[2], (std::vector<int>{3, 4}));
  EXPECT_EQ(t1.levels[1], (std::vector<int>{1, 2}));
}

TEST(RegistrationTree, DuplicatesAndTiesStillSpan) {
  // Images 0,1,2 are duplicates (affinity exactly 1: SciPy would drop those
  // zero-distance edges and leave a forest), 3 and 4 are unrelated to everything.
  const int n = 5;
  Eigen::MatrixXd a = Eigen::MatrixXd::Constant(n, n, 0.2);
  a.topLeftCorner(3, 3).setOnes();
  a(3, 3) = a(4, 4) = 1;
  for (TreeType type : {TreeType::MST, TreeType::SPT})
    for (int k = 0; k <= 2; ++k) {
      const RegistrationTree t = build_registration_tree(a, type, k);
      expect_valid_tree(t, n);
      EXPECT_EQ(t.root, 0);  // columns 0-2 tie on the largest sum: the first wins
      EXPECT_EQ(t.parent[1], 0);
      EXPECT_EQ(t.parent[2], 0);
    }
  // All affinities equal: stable row-major tie order gives the star around image 0.
  const Eigen::MatrixXd flat = Eigen::MatrixXd::Constant(6, 6, 0.5);
  const RegistrationTree star = build_registration_tree(flat, TreeType::MST, 0, 3);
  expect_valid_tree(star, 6);
  EXPECT_EQ(star.parent, (std::vector<int>{3, 0, 0, -1, 0, 0}));
  // Non-finite affinities are last-resort edges, never a reason to drop an image.
  Eigen::MatrixXd bad = random_affinity(6, 7);
  bad.row(4).setConstant(NAN);
  bad.col(4).setConstant(NAN);
  for (TreeType type : {TreeType::MST, TreeType::SPT}) expect_valid_tree(build_registration_tree(bad, type, 1), 6);
  EXPECT_NE(select_root(bad), 4);
}

TEST(RegistrationTree, TinySizesAndErrors) {
  const RegistrationTree one = build_registration_tree(Eigen::MatrixXd::Ones(1, 1), TreeType::MST, 3);
  EXPECT_EQ(one.root, 0);
  EXPECT_EQ(one.parent, std::vector<int>{-1});
  EXPECT_EQ(one.levels.size(), 1u);
  EXPECT_EQ(one.ref_index(), std::vector<int>{0});
  Eigen::MatrixXd two(2, 2);
  two << 1, 0.3, 0.3, 1;
  for (TreeType type : {TreeType::MST, TreeType::SPT}) {
    const RegistrationTree t = build_registration_tree(two, type, 2, 1);
    EXPECT_EQ(t.parent, (std::vector<int>{1, -1}));
    EXPECT_EQ(t.ref_index(), (std::vector<int>{1, 1}));
    EXPECT_EQ(t.levels, (std::vector<std::vector<int>>{{1}, {0}}));
  }
  EXPECT_THROW(build_registration_tree(Eigen::MatrixXd(0, 0), TreeType::MST, 0), Error);
  EXPECT_THROW(build_registration_tree(Eigen::MatrixXd::Ones(2, 3), TreeType::MST, 0), Error);
  EXPECT_THROW(build_registration_tree(two, TreeType::MST, 0, 2), Error);
  EXPECT_THROW(build_registration_tree(two, TreeType::MST, -1), Error);
  EXPECT_THROW(parse_tree_type("BFS"), Error);
  EXPECT_EQ(parse_tree_type("spt"), TreeType::SPT);
  EXPECT_THROW(tree_from_parents({1, 0}), Error);        // cycle, no root
  EXPECT_THROW(tree_from_parents({-1, 2, 1}), Error);    // cycle detached from the root
  EXPECT_THROW(tree_from_parents({-1, -1}), Error);      // two roots
}
