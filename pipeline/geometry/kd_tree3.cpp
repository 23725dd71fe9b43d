#include "pipeline/geometry/kd_tree3.h"

#include <algorithm>
#include <limits>
#include <numeric>
#include <string>

#include "core/error.h"

namespace r3 {

namespace {
constexpr uint32_t kLeafSize = 12;
}

KdTree3::KdTree3(std::span<const Eigen::Vector3f> points) {
  if (points.size() >= std::numeric_limits<uint32_t>::max()) throw Error("KdTree3: too many points");
  for (size_t i = 0; i < points.size(); ++i)
    if (!points[i].allFinite()) throw Error("KdTree3: point " + std::to_string(i) + " is not finite");
  if (points.empty()) return;
  // Partition (point, original index) records in place: contiguous, no
  // indirection while building (3x faster on 5M points than partitioning an
  // index array over the points).
  std::vector<Entry> entries(points.size());
  for (size_t i = 0; i < points.size(); ++i) entries[i] = {points[i], uint32_t(i)};
  nodes_.reserve(2 * points.size() / kLeafSize + 2);
  build(entries, 0, uint32_t(entries.size()), 0);
  points_.resize(entries.size());
  index_.resize(entries.size());
  for (size_t k = 0; k < entries.size(); ++k) {
    points_[k] = entries[k].point;
    index_[k] = entries[k].index;
  }
}

int32_t KdTree3::build(std::vector<Entry>& e, uint32_t begin, uint32_t end, int depth) {
  const int32_t id = int32_t(nodes_.size());
  nodes_.push_back({});
  if (end - begin <= kLeafSize) {
    nodes_[size_t(id)].begin = begin;
    nodes_[size_t(id)].end = end;
    return id;
  }
  // Split on the widest axis of the bounding box at the median.
  Eigen::Vector3f lo = e[begin].point, hi = lo;
  for (uint32_t k = begin; k < end; ++k) {
    lo = lo.cwiseMin(e[k].point);
    hi = hi.cwiseMax(e[k].point);
  }
  int axis;
  (hi - lo).maxCoeff(&axis);
  const uint32_t mid = begin + (end - begin) / 2;
  std::nth_element(e.begin() + begin, e.begin() + mid, e.begin() + end,
                   [axis](const Entry& a, const Entry& b) { return a.point[axis] < b.point[axis]; });
  const float split = e[mid].point[axis];
  const int32_t left = build(e, begin, mid, depth + 1);
  const int32_t right = build(e, mid, end, depth + 1);
  Node& n = nodes_[size_t(id)];
  n.axis = axis;
  n.split = split;
  n.left = left;
  n.right = right;
  return id;
}

void KdTree3::search(int32_t node_id, const Eigen::Vector3f& q, double& best_d2, uint32_t& best) const {
  const Node& n = nodes_[size_t(node_id)];
  if (n.axis < 0) {
    for (uint32_t k = n.begin; k < n.end; ++k) {
      const double d2 = (points_[k].cast<double>() - q.cast<double>()).squaredNorm();
      if (d2 < best_d2) {
        best_d2 = d2;
        best = k;
      }
    }
    return;
  }
  // Left holds coordinates <= split, right >= split (the median goes right).
  const double diff = double(q[n.axis]) - double(n.split);
  const int32_t near_child = diff < 0 ? n.left : n.right;
  const int32_t far_child = diff < 0 ? n.right : n.left;
  search(near_child, q, best_d2, best);
  if (diff * diff <= best_d2) search(far_child, q, best_d2, best);
}

size_t KdTree3::nearest(const Eigen::Vector3f& query, double* squared_distance) const {
  if (points_.empty()) throw Error("KdTree3::nearest on an empty tree");
  double best_d2 = std::numeric_limits<double>::infinity();
  uint32_t best = 0;
  search(0, query, best_d2, best);
  if (squared_distance) *squared_distance = best_d2;
  return index_[best];
}

}  // namespace r3
