#pragma once
// The registration tree of Regist3R (regist3r/utils.py: MST / SPT and depth
// compression): every image is registered from its parent, starting at the root.
// Distance = 1 - affinity. MST = SciPy's Kruskal semantics, SPT = the official
// dense Dijkstra; then K passes of depth compression. The spanning part is the
// one-root case of the keyframe forest (registration_forest.h).
//
// Deviations from the official code, all chosen so that one tree always spans
// every image:
//  - SciPy drops distances with |d| <= 1e-8 (duplicate images) and non-finite
//    ones as "no edge", which can give a forest and silently drop images. Here a
//    near-zero distance is a valid (tiny) edge, and a non-finite distance is an
//    edge of last resort, ranked after every finite one.
//  - SPT: negative distances (affinity > 1, e.g. rounding on duplicates) count
//    as 0, since Dijkstra is undefined with them; non-finite ones count as 1e30.
//  - A NaN column sum never wins the root selection (torch.argmax would pick it).
#include <string>
#include <vector>

#include <Eigen/Core>

namespace r3 {

enum class TreeType { MST, SPT };
// "MST"/"SPT" (case-insensitive); throws r3::Error otherwise.
TreeType parse_tree_type(const std::string& name);
const char* tree_type_name(TreeType t);

// Arithmetic of D = 1 - A and of the SPT path sums. The official code runs them
// in float32 for the normdist/pairwise affinities (torch float32 -> numpy) and in
// float64 for ASMK scores.
enum class DistancePrecision { Float32, Float64 };

struct RegistrationTree {
  int root = -1;
  std::vector<int> parent;                 // parent[root] = -1
  std::vector<int> depth;                  // edges from the root
  std::vector<std::vector<int>> children;  // official child order; children[root][0] is the bootstrap partner
  std::vector<std::vector<int>> levels;    // levels[d]: nodes at depth d in the official traversal order

  int size() const { return static_cast<int>(parent.size()); }
  // ref_index of the official results: the parent each image is registered from, the root itself.
  std::vector<int> ref_index() const;
};

// argmax_j sum_i A[i,j] (column sums, diagonal included), first maximum on ties.
int select_root(const Eigen::MatrixXd& affinity);

// Builds the tree from an N x N affinity (N >= 1; need not be symmetric: the MST
// uses min(D[i,j], D[j,i]), the SPT the directed D[parent][child]). `root` < 0
// selects it with select_root. `compress_passes` >= 0. Throws r3::Error on a
// non-square or empty matrix, a root out of range or a negative pass count.
RegistrationTree build_registration_tree(const Eigen::MatrixXd& affinity, TreeType type,
                                         int compress_passes, int root = -1,
                                         DistancePrecision precision = DistancePrecision::Float32);

// Tree from a parent array (exactly one -1, every node reaching it): children in
// ascending index order, like the official _build_tree. Throws r3::Error otherwise.
RegistrationTree tree_from_parents(const std::vector<int>& parent);

// One pass of the official depth compression: every node at even depth >= 2 is
// moved, in BFS order, to the end of its grandparent's child list.
void compress_depth(RegistrationTree& tree);

}  // namespace r3
