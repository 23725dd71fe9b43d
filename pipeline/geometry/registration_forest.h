#pragma once
// The hierarchical registration forest of Regist3R's large-scale
// reconstruction (paper appendix): a virtual node at distance 0 to every
// keyframe, no edge between two keyframes, the MST (or SPT) grown from the
// virtual node over D = 1 - affinity, the virtual node removed: every keyframe
// roots one tree and every other image hangs from exactly one keyframe.
//
// With one root this is exactly the registration tree of registration_tree.h
// (same edge order, ties and traversal): the tree builder calls these
// functions with its root, so a one-keyframe forest is the plain tree.
#include <vector>

#include <Eigen/Core>

#include "pipeline/geometry/registration_tree.h"

namespace r3 {

// A forest over a set of images (every image, or a subset such as the keyframes
// alone); images outside it have parent -1, depth -1, tree_root -1 and appear
// in no level.
struct RegistrationForest {
  std::vector<int> roots;                  // the trees' roots (keyframes) in the order given; levels[0]
  std::vector<int> parent;                 // -1 for roots (and images outside the forest)
  std::vector<int> depth;                  // edges from the node's own root
  std::vector<int> tree_root;              // the root each node hangs from; the root itself for a root
  std::vector<std::vector<int>> children;  // ascending index order, then the nodes depth compression moved
  std::vector<std::vector<int>> levels;    // levels[d]: nodes at depth d, roots' trees in root order, BFS order

  int size() const { return static_cast<int>(parent.size()); }
  bool contains(int i) const { return depth[size_t(i)] >= 0; }
  int num_nodes() const;  // images in the forest
};

// D[i][j] = 1 - A[i][j] in the requested arithmetic (float32 like the
// official code for normdist affinities), returned as double.
Eigen::MatrixXd registration_distances(const Eigen::MatrixXd& affinity, DistancePrecision precision);

// Parents of the minimum spanning forest (MST: SciPy's Kruskal order, ties by
// the row-major position of the entry, an edge {i,j} weighted by the smaller
// of D[i,j] and D[j,i]) or the shortest-path forest (SPT: the official dense
// Dijkstra, started from every root at distance 0, negative distances as 0,
// non-finite ones as 1e30) with the given roots; a non-finite MST distance is
// an edge of last resort. `distances` is N x N; roots distinct and in range.
std::vector<int> spanning_forest_parents(const Eigen::MatrixXd& distances, const std::vector<int>& roots,
                                         TreeType type, DistancePrecision precision);

// The forest over all N images of an N x N affinity rooted at `roots`, then
// `compress_passes` passes of the official depth compression inside every tree.
// Throws r3::Error on a non-square or empty matrix, no roots, a root out of
// range or given twice, or a negative pass count.
RegistrationForest build_registration_forest(const Eigen::MatrixXd& affinity, const std::vector<int>& roots,
                                             TreeType type, int compress_passes,
                                             DistancePrecision precision = DistancePrecision::Float32);

// The forest of a parent array over `n` nodes: `roots` (parent -1) in that
// order, `members` the nodes in the forest (roots included; every member's
// parent a member). Children in ascending index order. Throws r3::Error on a
// cycle, a member whose parent is outside, or a root with a parent.
RegistrationForest forest_from_parents(const std::vector<int>& parent, const std::vector<int>& roots,
                                       const std::vector<int>& members);

// A registration tree as a forest of one tree (same children order and levels).
RegistrationForest forest_from_tree(const RegistrationTree& tree);

// One pass of the official depth compression in every tree of the forest:
// nodes at even depth >= 2 (from their own root) move, in BFS order, to the end
// of their grandparent's child list (as compress_depth does for one tree).
void compress_forest_depth(RegistrationForest& forest);

}  // namespace r3
