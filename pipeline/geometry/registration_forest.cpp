#include "pipeline/geometry/registration_forest.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <numeric>
#include <queue>
#include <utility>

#include "core/error.h"

namespace r3 {
namespace {

// Kruskal with SciPy's order: ascending distance, ties by the row-major
// position of the entry; an edge {i,j} counts with the smaller of its two
// directed entries. The roots start as one component (the virtual node joined
// to each at distance 0), so no edge between two roots is ever taken and every
// other node ends in the tree of exactly one root.
std::vector<int> msf_parents(const Eigen::MatrixXd& d, const std::vector<int>& roots) {
  const int n = static_cast<int>(d.rows());
  struct Edge {
    bool finite;
    double w;
    int64_t pos;  // row-major position of the entry that ranks the edge
    int a, b;
  };
  std::vector<Edge> edges;
  edges.reserve(static_cast<size_t>(n) * size_t(n > 0 ? n - 1 : 0) / 2);
  auto key_less = [](bool fa, double wa, int64_t pa, bool fb, double wb, int64_t pb) {
    if (fa != fb) return fa;  // finite edges first
    if (fa && wa != wb) return wa < wb;
    return pa < pb;
  };
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      const double wij = d(i, j), wji = d(j, i);
      const int64_t pij = int64_t{i} * n + j, pji = int64_t{j} * n + i;
      const bool fij = std::isfinite(wij), fji = std::isfinite(wji);
      if (key_less(fij, wij, pij, fji, wji, pji))
        edges.push_back({fij, wij, pij, i, j});
      else
        edges.push_back({fji, wji, pji, i, j});
    }
  std::sort(edges.begin(), edges.end(), [&](const Edge& x, const Edge& y) {
    return key_less(x.finite, x.w, x.pos, y.finite, y.w, y.pos);
  });
  std::vector<int> uf(static_cast<size_t>(n));
  std::iota(uf.begin(), uf.end(), 0);
  auto find = [&](int v) {
    while (uf[size_t(v)] != v) v = uf[size_t(v)] = uf[size_t(uf[size_t(v)])];
    return v;
  };
  for (int r : roots) uf[size_t(find(r))] = find(roots[0]);
  std::vector<std::vector<int>> adj(static_cast<size_t>(n));
  const int needed = n - static_cast<int>(roots.size());
  int taken = 0;
  for (const Edge& e : edges) {
    if (taken == needed) break;
    const int ra = find(e.a), rb = find(e.b);
    if (ra == rb) continue;
    uf[size_t(ra)] = rb;
    adj[size_t(e.a)].push_back(e.b);
    adj[size_t(e.b)].push_back(e.a);
    ++taken;
  }
  // In a forest the BFS parent of a node is unique, whatever the visiting order.
  std::vector<int> parent(static_cast<size_t>(n), -2);
  std::deque<int> queue;
  for (int r : roots) {
    parent[size_t(r)] = -1;
    queue.push_back(r);
  }
  while (!queue.empty()) {
    const int v = queue.front();
    queue.pop_front();
    for (int c : adj[size_t(v)])
      if (parent[size_t(c)] == -2) {
        parent[size_t(c)] = v;
        queue.push_back(c);
      }
  }
  return parent;
}

// The official dense Dijkstra, from every root at distance 0: pop (dist, node)
// in lexicographic order, relax every v != u with a strict '<', lazily skip
// stale heap entries. A root is never relaxed (nothing is shorter than 0).
template <class Real>
std::vector<int> spf_parents(const Eigen::MatrixXd& d, const std::vector<int>& roots) {
  const int n = static_cast<int>(d.rows());
  constexpr Real kUnknown = static_cast<Real>(1e30);
  auto edge = [&](int u, int v) {
    const Real w = static_cast<Real>(d(u, v));
    if (!std::isfinite(w)) return kUnknown;
    return w < Real(0) ? Real(0) : w;
  };
  std::vector<Real> dist(static_cast<size_t>(n), std::numeric_limits<Real>::infinity());
  std::vector<int> prev(static_cast<size_t>(n), -1);
  using Item = std::pair<Real, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
  for (int r : roots) {
    dist[size_t(r)] = 0;
    heap.push({Real(0), r});
  }
  while (!heap.empty()) {
    const auto [du, u] = heap.top();
    heap.pop();
    if (du > dist[size_t(u)]) continue;
    for (int v = 0; v < n; ++v) {
      if (v == u) continue;
      const Real nd = static_cast<Real>(dist[size_t(u)] + edge(u, v));
      if (nd < dist[size_t(v)]) {
        dist[size_t(v)] = nd;
        prev[size_t(v)] = u;
        heap.push({nd, v});
      }
    }
  }
  for (int r : roots) prev[size_t(r)] = -1;
  return prev;
}

void check_roots(const std::vector<int>& roots, int n) {
  if (roots.empty()) throw Error("registration forest: no roots");
  std::vector<char> seen(static_cast<size_t>(n), 0);
  for (int r : roots) {
    if (r < 0 || r >= n)
      throw Error("registration forest: root " + std::to_string(r) + " out of range (" + std::to_string(n) + " images)");
    if (seen[size_t(r)]++) throw Error("registration forest: root " + std::to_string(r) + " given twice");
  }
}

// Depth, tree_root and levels from roots/children; throws unless exactly
// `expected` nodes are reached.
void finish(RegistrationForest& f, int expected) {
  const int n = f.size();
  f.depth.assign(size_t(n), -1);
  f.tree_root.assign(size_t(n), -1);
  f.levels.clear();
  std::vector<int> level = f.roots;
  for (int r : f.roots) {
    f.depth[size_t(r)] = 0;
    f.tree_root[size_t(r)] = r;
  }
  int seen = int(level.size());
  while (!level.empty()) {
    std::vector<int> next;
    for (int v : level)
      for (int c : f.children[size_t(v)]) {
        if (f.depth[size_t(c)] >= 0) throw Error("registration forest: node " + std::to_string(c) + " reached twice");
        f.depth[size_t(c)] = f.depth[size_t(v)] + 1;
        f.tree_root[size_t(c)] = f.tree_root[size_t(v)];
        next.push_back(c);
      }
    seen += static_cast<int>(next.size());
    f.levels.push_back(std::move(level));
    level = std::move(next);
  }
  if (seen != expected)
    throw Error("registration forest: " + std::to_string(expected - seen) + " node(s) do not reach a root");
}

}  // namespace

int RegistrationForest::num_nodes() const {
  int count = 0;
  for (const auto& level : levels) count += static_cast<int>(level.size());
  return count;
}

Eigen::MatrixXd registration_distances(const Eigen::MatrixXd& a, DistancePrecision precision) {
  const Eigen::Index n = a.rows();
  Eigen::MatrixXd d(n, a.cols());
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < a.cols(); ++j)
      d(i, j) = precision == DistancePrecision::Float32 ? double(1.0f - static_cast<float>(a(i, j))) : 1.0 - a(i, j);
  return d;
}

std::vector<int> spanning_forest_parents(const Eigen::MatrixXd& distances, const std::vector<int>& roots,
                                         TreeType type, DistancePrecision precision) {
  check_roots(roots, int(distances.rows()));
  if (type == TreeType::MST) return msf_parents(distances, roots);
  return precision == DistancePrecision::Float32 ? spf_parents<float>(distances, roots)
                                                 : spf_parents<double>(distances, roots);
}

RegistrationForest forest_from_parents(const std::vector<int>& parent, const std::vector<int>& roots,
                                       const std::vector<int>& members) {
  const int n = static_cast<int>(parent.size());
  check_roots(roots, n);
  std::vector<char> member(static_cast<size_t>(n), 0);
  for (int m : members) {
    if (m < 0 || m >= n) throw Error("registration forest: node " + std::to_string(m) + " out of range");
    member[size_t(m)] = 1;
  }
  RegistrationForest f;
  f.roots = roots;
  f.parent.assign(size_t(n), -1);
  f.children.assign(size_t(n), {});
  std::vector<char> is_root(static_cast<size_t>(n), 0);
  for (int r : roots) {
    if (!member[size_t(r)]) throw Error("registration forest: root " + std::to_string(r) + " is not a member");
    if (parent[size_t(r)] != -1) throw Error("registration forest: root " + std::to_string(r) + " has a parent");
    is_root[size_t(r)] = 1;
  }
  int count = 0;
  for (int i = 0; i < n; ++i) {
    if (!member[size_t(i)]) continue;
    ++count;
    if (is_root[size_t(i)]) continue;
    const int p = parent[size_t(i)];
    if (p < 0 || p >= n || p == i || !member[size_t(p)])
      throw Error("registration forest: invalid parent " + std::to_string(p) + " of node " + std::to_string(i));
    f.parent[size_t(i)] = p;
    f.children[size_t(p)].push_back(i);  // ascending index order
  }
  finish(f, count);
  return f;
}

RegistrationForest forest_from_tree(const RegistrationTree& tree) {
  RegistrationForest f;
  f.roots = {tree.root};
  f.parent = tree.parent;
  f.depth = tree.depth;
  f.children = tree.children;
  f.levels = tree.levels;
  f.tree_root.assign(tree.parent.size(), tree.root);
  return f;
}

void compress_forest_depth(RegistrationForest& f) {
  // Collect first (BFS over the current child lists from every root), then
  // move in that order; within one tree the order is that tree's own BFS.
  std::vector<int> movers;
  std::deque<std::pair<int, int>> queue;
  for (int r : f.roots) queue.push_back({r, 0});
  int members = 0;
  while (!queue.empty()) {
    const auto [v, dv] = queue.front();
    queue.pop_front();
    ++members;
    if (dv >= 2 && dv % 2 == 0) movers.push_back(v);
    for (int c : f.children[size_t(v)]) queue.push_back({c, dv + 1});
  }
  for (int v : movers) {
    const int p = f.parent[size_t(v)];
    const int g = f.parent[size_t(p)];  // odd-depth parents never move, so g is the original grandparent
    auto& siblings = f.children[size_t(p)];
    siblings.erase(std::find(siblings.begin(), siblings.end(), v));
    f.children[size_t(g)].push_back(v);
    f.parent[size_t(v)] = g;
  }
  finish(f, members);
}

RegistrationForest build_registration_forest(const Eigen::MatrixXd& affinity, const std::vector<int>& roots,
                                             TreeType type, int compress_passes, DistancePrecision precision) {
  const Eigen::Index n = affinity.rows();
  if (n == 0 || affinity.cols() != n)
    throw Error("affinity matrix must be square and non-empty, got " + std::to_string(affinity.rows()) + "x" +
                std::to_string(affinity.cols()));
  if (compress_passes < 0) throw Error("tree compression passes must be >= 0, got " + std::to_string(compress_passes));
  check_roots(roots, int(n));
  const std::vector<int> parent =
      spanning_forest_parents(registration_distances(affinity, precision), roots, type, precision);
  std::vector<int> all(static_cast<size_t>(n));
  std::iota(all.begin(), all.end(), 0);
  RegistrationForest f = forest_from_parents(parent, roots, all);
  // After ceil(log2(max depth)) passes nothing moves any more.
  for (int k = 0; k < compress_passes; ++k) {
    if (static_cast<int>(f.levels.size()) - 1 < 2) break;
    compress_forest_depth(f);
  }
  return f;
}

}  // namespace r3
