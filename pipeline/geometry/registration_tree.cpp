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

namespace r3 {
namespace {

// D[i][j] = 1 - A[i][j] in the requested arithmetic, returned as double.
Eigen::MatrixXd distances(const Eigen::MatrixXd& a, DistancePrecision precision) {
  const Eigen::Index n = a.rows();
  Eigen::MatrixXd d(n, n);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < n; ++j)
      d(i, j) = precision == DistancePrecision::Float32 ? double(1.0f - static_cast<float>(a(i, j))) : 1.0 - a(i, j);
  return d;
}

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

// Kruskal with SciPy's order: ascending distance, ties by the row-major position
// of the entry; an edge {i,j} counts with the smaller of its two directed entries.
std::vector<int> mst_parents(const Eigen::MatrixXd& d, int root) {
  const int n = static_cast<int>(d.rows());
  struct Edge {
    bool finite;
    double w;
    int64_t pos;  // row-major position of the entry that ranks the edge
    int a, b;
  };
  std::vector<Edge> edges;
  edges.reserve(static_cast<size_t>(n) * (n - 1) / 2);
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
  std::vector<int> uf(n);
  std::iota(uf.begin(), uf.end(), 0);
  auto find = [&](int v) {
    while (uf[v] != v) v = uf[v] = uf[uf[v]];
    return v;
  };
  std::vector<std::vector<int>> adj(n);
  int taken = 0;
  for (const Edge& e : edges) {
    if (taken == n - 1) break;
    const int ra = find(e.a), rb = find(e.b);
    if (ra == rb) continue;
    uf[ra] = rb;
    adj[e.a].push_back(e.b);
    adj[e.b].push_back(e.a);
    ++taken;
  }
  // In a tree the BFS parent of a node is unique, whatever the visiting order.
  std::vector<int> parent(n, -2);
  parent[root] = -1;
  std::deque<int> queue{root};
  while (!queue.empty()) {
    const int v = queue.front();
    queue.pop_front();
    for (int c : adj[v])
      if (parent[c] == -2) {
        parent[c] = v;
        queue.push_back(c);
      }
  }
  return parent;
}

// The official dense Dijkstra: pop (dist, node) in lexicographic order, relax
// every v != u with a strict '<', lazily skip stale heap entries.
template <class Real>
std::vector<int> spt_parents(const Eigen::MatrixXd& d, int root) {
  const int n = static_cast<int>(d.rows());
  constexpr Real kUnknown = static_cast<Real>(1e30);
  auto edge = [&](int u, int v) {
    const Real w = static_cast<Real>(d(u, v));
    if (!std::isfinite(w)) return kUnknown;
    return w < Real(0) ? Real(0) : w;
  };
  std::vector<Real> dist(n, std::numeric_limits<Real>::infinity());
  std::vector<int> prev(n, -1);
  dist[root] = 0;
  using Item = std::pair<Real, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
  heap.push({Real(0), root});
  while (!heap.empty()) {
    const auto [du, u] = heap.top();
    heap.pop();
    if (du > dist[u]) continue;
    for (int v = 0; v < n; ++v) {
      if (v == u) continue;
      const Real nd = static_cast<Real>(dist[u] + edge(u, v));
      if (nd < dist[v]) {
        dist[v] = nd;
        prev[v] = u;
        heap.push({nd, v});
      }
    }
  }
  prev[root] = -1;
  return prev;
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
  const Eigen::MatrixXd d = distances(affinity, precision);
  std::vector<int> parent;
  if (type == TreeType::MST)
    parent = mst_parents(d, root);
  else if (precision == DistancePrecision::Float32)
    parent = spt_parents<float>(d, root);
  else
    parent = spt_parents<double>(d, root);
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
