#include "pipeline/geometry/registration_tree.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <deque>
#include <limits>
#include <numeric>
#include <queue>
#include <utility>

#include "core/error.h"
#include "pipeline/geometry/registration_forest.h"

namespace r3 {
namespace {

// Recomputes depth and levels from root/children.
void finish(RegistrationTree& t) {
  const int n = t.size();
  t.depth.assign(n, -1);
  t.levels.clear();
  std::vector<int> level{t.root};
  t.depth[t.root] = 0;
  int seen = 1;
  while (!level.empty()) {
    std::vector<int> next;
    for (int v : level)
      for (int c : t.children[v]) {
        t.depth[c] = t.depth[v] + 1;
        next.push_back(c);
      }
    seen += static_cast<int>(next.size());
    t.levels.push_back(std::move(level));
    level = std::move(next);
  }
  if (seen != n) throw Error("registration tree: internal error, the tree does not span all images");
}

}  // namespace

TreeType parse_tree_type(const std::string& name) {
  std::string up = name;
  std::transform(up.begin(), up.end(), up.begin(), [](unsigned char c) { return static_cast<char>(std::toupper(c)); });
  if (up == "MST") return TreeType::MST;
  if (up == "SPT") return TreeType::SPT;
  throw Error("unknown tree type '" + name + "' (expected MST or SPT)");
}

const char* tree_type_name(TreeType t) { return t == TreeType::MST ? "MST" : "SPT"; }

std::vector<int> RegistrationTree::ref_index() const {
  std::vector<int> r = parent;
  if (root >= 0) r[root] = root;
  return r;
}

int select_root(const Eigen::MatrixXd& affinity) {
  if (affinity.rows() == 0 || affinity.rows() != affinity.cols())
    throw Error("affinity matrix must be square and non-empty, got " + std::to_string(affinity.rows()) + "x" +
                std::to_string(affinity.cols()));
  int best = 0;
  double best_sum = -std::numeric_limits<double>::infinity();
  for (Eigen::Index j = 0; j < affinity.cols(); ++j) {
    const double s = affinity.col(j).sum();
    if (s > best_sum) {  // strict: the first maximum wins; NaN never does
      best_sum = s;
      best = static_cast<int>(j);
    }
  }
  return best;
}

RegistrationTree tree_from_parents(const std::vector<int>& parent) {
  const int n = static_cast<int>(parent.size());
  if (n == 0) throw Error("registration tree: no nodes");
  RegistrationTree t;
  t.parent = parent;
  t.children.assign(n, {});
  for (int i = 0; i < n; ++i) {
    if (parent[i] == -1) {
      if (t.root >= 0) throw Error("registration tree: more than one root (" + std::to_string(t.root) + ", " +
                                   std::to_string(i) + ")");
      t.root = i;
    } else if (parent[i] < 0 || parent[i] >= n || parent[i] == i) {
      throw Error("registration tree: invalid parent " + std::to_string(parent[i]) + " of node " + std::to_string(i));
    } else {
      t.children[parent[i]].push_back(i);  // ascending index order
    }
  }
  if (t.root < 0) throw Error("registration tree: no root");
  finish(t);  // throws if some node does not reach the root (a cycle)
  return t;
}

void compress_depth(RegistrationTree& t) {
  // Collect first (BFS over the current child lists), then move in that order.
  std::vector<int> movers;
  std::deque<std::pair<int, int>> queue{{t.root, 0}};
  while (!queue.empty()) {
    const auto [v, dv] = queue.front();
    queue.pop_front();
    if (dv >= 2 && dv % 2 == 0) movers.push_back(v);
    for (int c : t.children[v]) queue.push_back({c, dv + 1});
  }
  for (int v : movers) {
    const int p = t.parent[v];
    const int g = t.parent[p];  // odd-depth parents never move, so g is the original grandparent
    auto& siblings = t.children[p];
    siblings.erase(std::find(siblings.begin(), siblings.end(), v));
    t.children[g].push_back(v);
    t.parent[v] = g;
  }
  finish(t);
}

RegistrationTree build_registration_tree(const Eigen::MatrixXd& affinity, TreeType type, int compress_passes,
                                         int root, DistancePrecision precision) {
  const Eigen::Index n = affinity.rows();
  if (n == 0 || affinity.cols() != n)
    throw Error("affinity matrix must be square and non-empty, got " + std::to_string(affinity.rows()) + "x" +
                std::to_string(affinity.cols()));
  if (compress_passes < 0) throw Error("tree compression passes must be >= 0, got " + std::to_string(compress_passes));
  if (root < 0) root = select_root(affinity);
  if (root >= n) throw Error("root image " + std::to_string(root) + " out of range (" + std::to_string(n) + " images)");
  // The spanning forest of a single root: the tree (registration_forest.h).
  const std::vector<int> parent =
      spanning_forest_parents(registration_distances(affinity, precision), {root}, type, precision);
  RegistrationTree t = tree_from_parents(parent);
  // After ceil(log2(max depth)) passes nothing moves any more.
  for (int k = 0; k < compress_passes; ++k) {
    const int max_depth = static_cast<int>(t.levels.size()) - 1;
    if (max_depth < 2) break;
    compress_depth(t);
  }
  return t;
}

}  // namespace r3
