#include "pipeline/distribution/subtree_split.h"

#include <algorithm>
#include <numeric>
#include <string>

#include "core/error.h"

namespace r3 {

SubtreeSplit split_into_subtrees(const std::vector<int>& parent, const std::vector<std::vector<int>>& levels,
                                 int workers) {
  if (workers < 1) throw Error("split_into_subtrees: " + std::to_string(workers) + " workers, need at least 1");
  const int n = int(parent.size());
  std::vector<int> depth(size_t(n), -1);
  for (size_t d = 0; d < levels.size(); ++d)
    for (int v : levels[d]) {
      if (v < 0 || v >= n || depth[size_t(v)] >= 0)
        throw Error("split_into_subtrees: node " + std::to_string(v) + " out of range or in two levels");
      const int p = parent[size_t(v)];
      if ((d == 0) != (p < 0) || (d > 0 && depth[size_t(p)] != int(d) - 1))
        throw Error("split_into_subtrees: node " + std::to_string(v) + " at depth " + std::to_string(d) +
                    " does not hang from a node one level up");
      depth[size_t(v)] = int(d);
    }

  // Nodes with children per depth, and the size of every subtree below a node.
  std::vector<int64_t> below(size_t(n), 0);
  for (size_t d = levels.size(); d-- > 1;)
    for (int v : levels[d]) below[size_t(parent[size_t(v)])] += below[size_t(v)] + 1;
  std::vector<int> parents_at(levels.size(), 0);
  for (size_t d = 0; d < levels.size(); ++d)
    for (int v : levels[d]) parents_at[d] += below[size_t(v)] > 0;

  SubtreeSplit s;
  s.workers = workers;
  s.subtree_roots.assign(size_t(workers), {});
  s.nodes.assign(size_t(workers), {});
  s.worker_of.assign(size_t(n), -1);
  int split = -1;
  for (size_t d = 0; d < levels.size(); ++d)
    if (parents_at[d] >= workers) {
      split = int(d);
      break;
    }
  if (split < 0) {  // no depth has enough: the one with the most
    int best = 0;
    for (size_t d = 0; d < levels.size(); ++d)
      if (parents_at[d] > best) best = parents_at[d], split = int(d);
  }
  s.split_depth = split;
  if (split < 0) return s;  // nothing to register

  for (int d = 1; d <= split; ++d) s.shared.insert(s.shared.end(), levels[size_t(d)].begin(), levels[size_t(d)].end());
  // Deal the subtrees: largest first, to the least loaded worker.
  std::vector<int> roots;
  for (int v : levels[size_t(split)])
    if (below[size_t(v)] > 0) roots.push_back(v);
  std::stable_sort(roots.begin(), roots.end(), [&](int a, int b) { return below[size_t(a)] > below[size_t(b)]; });
  std::vector<int64_t> load(size_t(workers), 0);
  std::vector<int> owner(size_t(n), -1);
  for (int r : roots) {
    const int w = int(std::min_element(load.begin(), load.end()) - load.begin());
    load[size_t(w)] += below[size_t(r)];
    owner[size_t(r)] = w;
  }
  // Each worker's roots in level order, its nodes breadth-first.
  for (int v : levels[size_t(split)])
    if (owner[size_t(v)] >= 0) s.subtree_roots[size_t(owner[size_t(v)])].push_back(v);
  for (size_t d = size_t(split) + 1; d < levels.size(); ++d)
    for (int v : levels[d]) {
      owner[size_t(v)] = owner[size_t(parent[size_t(v)])];
      s.worker_of[size_t(v)] = owner[size_t(v)];
      s.nodes[size_t(owner[size_t(v)])].push_back(v);
    }
  return s;
}

}  // namespace r3
