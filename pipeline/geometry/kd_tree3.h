#pragma once
// Static 3D kd-tree for exact nearest-neighbour queries (point-cloud metrics,
// ICP). Median splits on the widest axis, leaves of 12 points stored
// contiguously in leaf order, distances in double. Kept instead of nanoflann
// (Debian's libnanoflann-dev 1.4.3) after `regist3r bench eval`: on 5M points
// its queries ran 3.5x faster than nanoflann's (see README, "Evaluation").
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

namespace r3 {

class KdTree3 {
 public:
  // Copies the points; non-finite points are not allowed (r3::Error).
  explicit KdTree3(std::span<const Eigen::Vector3f> points);
  size_t size() const { return points_.size(); }
  // Index into the constructor's points of the nearest one and its squared
  // distance; the tree must not be empty.
  size_t nearest(const Eigen::Vector3f& query, double* squared_distance = nullptr) const;

 private:
  struct Node {
    float split = 0;
    int32_t axis = -1;          // -1: leaf holding [begin, end)
    uint32_t begin = 0, end = 0;
    int32_t left = -1, right = -1;
  };
  struct Entry {
    Eigen::Vector3f point;
    uint32_t index;
  };
  int32_t build(std::vector<Entry>& entries, uint32_t begin, uint32_t end, int depth);
  void search(int32_t node, const Eigen::Vector3f& q, double& best_d2, uint32_t& best) const;

  std::vector<Eigen::Vector3f> points_;  // permuted into leaf order
  std::vector<uint32_t> index_;          // original index of points_[k]
  std::vector<Node> nodes_;
};

}  // namespace r3
