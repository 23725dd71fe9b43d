#pragma once
// How the registration of a tree (or forest) is spread over W workers, devices
// or MPI ranks. Every registration needs only its parent's pointmap and
// confidence, so whole subtrees can go to different workers with results
// identical to one worker (each sample of a batch is computed on its own).
//
// The split: the levels are registered on worker 0 down to the first depth
// `split_depth` at which at least W nodes have children (the shallowest depth
// with the most such nodes when no depth has W); then the subtrees hanging
// from the nodes at that depth (their children and every descendant) are
// dealt to the workers largest first, each to the worker with the least work
// so far (ties: the lowest index). Deterministic, and a worker registers its
// nodes breadth-first as a single worker would.
#include <cstdint>
#include <vector>

namespace r3 {

struct SubtreeSplit {
  int workers = 1;
  // Depth of the subtree roots; -1 when nothing is split (no node has children).
  int split_depth = -1;
  // Registered on worker 0 first: every non-root node at depth <= split_depth,
  // level by level in the given order.
  std::vector<int> shared;
  // Per worker: the roots of its subtrees (nodes at split_depth, whose
  // pointmaps it receives), and the nodes it registers, level by level (and in
  // the given level order within a level).
  std::vector<std::vector<int>> subtree_roots;
  std::vector<std::vector<int>> nodes;
  // The worker that registers each node (-1: the roots of the forest and the
  // shared nodes, registered before the split).
  std::vector<int> worker_of;
};

// `parent[i]`: the node i is registered from (-1 for a root or a node outside
// the forest); `levels[d]`: the nodes at depth d in traversal order (levels[0]
// the roots). Throws r3::Error when workers < 1 or the levels and parents
// disagree.
SubtreeSplit split_into_subtrees(const std::vector<int>& parent, const std::vector<std::vector<int>>& levels,
                                 int workers);

}  // namespace r3
