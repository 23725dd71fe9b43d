// pipeline/distribution/subtree_split: every node registered exactly once,
// after its parent, on the worker that has its parent's pointmap; the split
// depth and the balance against brute force on random trees and forests.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <random>

#include "core/error.h"
#include "pipeline/distribution/subtree_split.h"

using namespace r3;

namespace {

struct Forest {
  std::vector<int> parent;
  std::vector<std::vector<int>> levels;
};

// A random forest: `roots` roots, then every node hangs from an earlier one
// (a bias towards recent nodes makes deep chains as well as bushy levels).
Forest random_forest(int n, int roots, std::mt19937& rng) {
  Forest f;
  f.parent.assign(size_t(n), -1);
  for (int v = roots; v < n; ++v) {
    std::uniform_int_distribution<int> any(0, v - 1), recent(std::max(0, v - 3), v - 1);
    f.parent[size_t(v)] = rng() % 3 == 0 ? recent(rng) : any(rng);
  }
  std::vector<int> depth(size_t(n), 0);
  for (int v = 0; v < n; ++v) depth[size_t(v)] = f.parent[size_t(v)] < 0 ? 0 : depth[size_t(f.parent[size_t(v)])] + 1;
  f.levels.resize(size_t(*std::max_element(depth.begin(), depth.end()) + 1));
  for (int v = 0; v < n; ++v) f.levels[size_t(depth[size_t(v)])].push_back(v);
  return f;
}

void check_split(const Forest& f, int workers) {
  SCOPED_TRACE("workers " + std::to_string(workers) + ", nodes " + std::to_string(f.parent.size()));
  const SubtreeSplit s = split_into_subtrees(f.parent, f.levels, workers);
  const int n = int(f.parent.size());
  std::vector<int> depth(static_cast<size_t>(n), 0);
  for (size_t d = 0; d < f.levels.size(); ++d)
    for (int v : f.levels[d]) depth[size_t(v)] = int(d);
  // Brute force: the split depth and each node's subtree size.
  std::vector<int> parents_at(f.levels.size(), 0);
  std::vector<int> size_below(size_t(n), 0);
  for (int v = 0; v < n; ++v)
    for (int p = f.parent[size_t(v)]; p >= 0; p = f.parent[size_t(p)]) ++size_below[size_t(p)];
  for (int v = 0; v < n; ++v) parents_at[size_t(depth[size_t(v)])] += size_below[size_t(v)] > 0;
  int expected_split = -1, best = 0;
  for (size_t d = 0; d < parents_at.size(); ++d)
    if (parents_at[d] >= workers) {
      expected_split = int(d);
      break;
    }
  if (expected_split < 0)
    for (size_t d = 0; d < parents_at.size(); ++d)
      if (parents_at[d] > best) best = parents_at[d], expected_split = int(d);
  EXPECT_EQ(s.split_depth, expected_split);

  // Exactly once, after the parent, on the worker that has the parent.
  std::vector<int> seen(size_t(n), 0);
  std::vector<char> known(size_t(n), 0);  // pointmap known before the split
  for (int v = 0; v < n; ++v) known[size_t(v)] = f.parent[size_t(v)] < 0;
  for (int v : s.shared) {
    ++seen[size_t(v)];
    EXPECT_TRUE(known[size_t(f.parent[size_t(v)])]) << "shared node " << v << " before its parent";
    EXPECT_LE(depth[size_t(v)], s.split_depth);
    known[size_t(v)] = 1;
  }
  std::vector<int64_t> load;
  for (int w = 0; w < workers; ++w) {
    std::vector<char> has(known);
    for (int r : s.subtree_roots[size_t(w)]) {
      EXPECT_EQ(depth[size_t(r)], s.split_depth);
      EXPECT_TRUE(known[size_t(r)]) << "subtree root " << r << " not registered before the split";
    }
    int last_depth = 0;
    for (int v : s.nodes[size_t(w)]) {
      ++seen[size_t(v)];
      const int p = f.parent[size_t(v)];
      const bool from_root = std::count(s.subtree_roots[size_t(w)].begin(), s.subtree_roots[size_t(w)].end(), p) > 0;
      EXPECT_TRUE(from_root || (has[size_t(p)] && s.worker_of[size_t(p)] == w))
          << "node " << v << " on worker " << w << " without its parent " << p;
      EXPECT_GE(depth[size_t(v)], last_depth) << "not breadth-first";
      EXPECT_EQ(s.worker_of[size_t(v)], w);
      last_depth = depth[size_t(v)];
      has[size_t(v)] = 1;
    }
    load.push_back(int64_t(s.nodes[size_t(w)].size()));
  }
  for (int v = 0; v < n; ++v) EXPECT_EQ(seen[size_t(v)], f.parent[size_t(v)] < 0 ? 0 : 1) << "node " << v;
  // Largest-first dealing: no worker has more than the least loaded plus the largest subtree.
  int64_t largest = 0;
  if (s.split_depth >= 0)
    for (int v : f.levels[size_t(s.split_depth)]) largest = std::max<int64_t>(largest, size_below[size_t(v)]);
  EXPECT_LE(*std::max_element(load.begin(), load.end()), *std::min_element(load.begin(), load.end()) + largest);
}

}  // namespace

TEST(SubtreeSplit, RandomTreesAndForestsAgainstBruteForce) {
  std::mt19937 rng(11);
  for (int n : {1, 3, 17, 61, 127, 400})
    for (int roots : {1, 3})
      for (int workers : {1, 2, 3, 7}) {
        if (roots > n) continue;
        check_split(random_forest(n, roots, rng), workers);
      }
}

TEST(SubtreeSplit, AChainStaysOnOneWorker) {
  Forest f;
  for (int v = 0; v < 6; ++v) {
    f.parent.push_back(v - 1);
    f.levels.push_back({v});
  }
  const SubtreeSplit s = split_into_subtrees(f.parent, f.levels, 4);
  EXPECT_EQ(s.split_depth, 0);
  EXPECT_EQ(s.nodes[0], (std::vector<int>{1, 2, 3, 4, 5}));
  for (int w = 1; w < 4; ++w) EXPECT_TRUE(s.nodes[size_t(w)].empty());
  check_split(f, 4);
}

TEST(SubtreeSplit, KeyframeTreesGoWholeToWorkers) {
  // Three roots (keyframes) with 4, 2 and 1 descendants: split at depth 0, the
  // largest tree to worker 0, the next to worker 1, the last to the lighter.
  Forest f{{-1, -1, -1, 0, 0, 3, 3, 1, 1, 2}, {{0, 1, 2}, {3, 4, 7, 8, 9}, {5, 6}}};
  const SubtreeSplit s = split_into_subtrees(f.parent, f.levels, 2);
  EXPECT_EQ(s.split_depth, 0);
  EXPECT_TRUE(s.shared.empty());
  EXPECT_EQ(s.subtree_roots[0], (std::vector<int>{0}));
  EXPECT_EQ(s.subtree_roots[1], (std::vector<int>{1, 2}));
  EXPECT_EQ(s.nodes[0], (std::vector<int>{3, 4, 5, 6}));
  EXPECT_EQ(s.nodes[1], (std::vector<int>{7, 8, 9}));
}

TEST(SubtreeSplit, RefusesBadInput) {
  Forest f{{-1, 0, 0}, {{0}, {1, 2}}};
  EXPECT_THROW(split_into_subtrees(f.parent, f.levels, 0), Error);
  EXPECT_THROW(split_into_subtrees(f.parent, {{0}, {1}, {2}}, 2), Error);  // 2 is not below 1
  EXPECT_THROW(split_into_subtrees(f.parent, {{0}, {1, 2, 2}}, 2), Error);
}
