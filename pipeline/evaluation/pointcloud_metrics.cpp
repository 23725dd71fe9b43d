#include "pipeline/evaluation/pointcloud_metrics.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <string>
#include <thread>
#include <vector>

#include "core/error.h"
#include "core/parallel.h"
#include "pipeline/geometry/kd_tree3.h"

namespace r3 {

namespace {

// Distances from every query to its nearest point in `tree`, in parallel.
std::vector<double> nn_distances(const KdTree3& tree, std::span<const Eigen::Vector3f> queries) {
  std::vector<double> d(queries.size());
  const unsigned threads = std::max(1u, std::min<unsigned>(std::thread::hardware_concurrency(),
                                                           unsigned(queries.size() / 4096 + 1)));
  std::atomic<size_t> next{0};
  const size_t chunk = 4096;
  auto work = [&] {
    for (size_t b = next.fetch_add(chunk); b < queries.size(); b = next.fetch_add(chunk)) {
      const size_t e = std::min(queries.size(), b + chunk);
      for (size_t i = b; i < e; ++i) {
        double d2;
        tree.nearest(queries[i], &d2);
        d[i] = std::sqrt(d2);
      }
    }
  };
  run_on_threads(threads, work);
  return d;
}

void mean_median(std::vector<double> v, double* mean, double* median) {
  double s = 0;
  for (double x : v) s += x;
  *mean = s / double(v.size());
  const size_t m = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + m, v.end());
  if (v.size() % 2 == 1) {
    *median = v[m];
  } else {
    const double hi = v[m];
    const double lo = *std::max_element(v.begin(), v.begin() + m);
    *median = 0.5 * (lo + hi);
  }
}

void check_cloud(std::span<const Eigen::Vector3f> c, const char* what) {
  if (c.empty()) throw Error(std::string("accuracy_completion: ") + what + " cloud is empty");
  for (size_t i = 0; i < c.size(); ++i)
    if (!c[i].allFinite())
      throw Error(std::string("accuracy_completion: ") + what + " point " + std::to_string(i) + " is not finite");
}

}  // namespace

PointCloudMetrics accuracy_completion(std::span<const Eigen::Vector3f> pred, std::span<const Eigen::Vector3f> gt) {
  check_cloud(pred, "predicted");
  check_cloud(gt, "ground-truth");
  PointCloudMetrics m;
  m.num_pred = pred.size();
  m.num_gt = gt.size();
  {
    KdTree3 gt_tree(gt);
    mean_median(nn_distances(gt_tree, pred), &m.accuracy, &m.accuracy_median);
  }
  {
    KdTree3 pred_tree(pred);
    mean_median(nn_distances(pred_tree, gt), &m.completion, &m.completion_median);
  }
  m.chamfer = 0.5 * (m.accuracy + m.completion);
  return m;
}

Similarity3d align_camera_centers(std::span<const Rigid3d> pred, std::span<const Rigid3d> gt) {
  if (pred.size() != gt.size())
    throw Error("align_camera_centers: " + std::to_string(pred.size()) + " vs " + std::to_string(gt.size()) + " poses");
  if (pred.size() < 2) throw Error("align_camera_centers: need at least 2 cameras");
  std::vector<Eigen::Vector3d> src, dst;
  for (size_t i = 0; i < pred.size(); ++i) {
    src.push_back(camera_center(pred[i]));
    dst.push_back(camera_center(gt[i]));
  }
  return umeyama(src, dst);
}

Similarity3d align_points(std::span<const Eigen::Vector3f> pred, std::span<const Eigen::Vector3f> gt) {
  if (pred.size() != gt.size())
    throw Error("align_points: " + std::to_string(pred.size()) + " vs " + std::to_string(gt.size()) + " points");
  std::vector<Eigen::Vector3d> src(pred.size()), dst(gt.size());
  for (size_t i = 0; i < pred.size(); ++i) {
    src[i] = pred[i].cast<double>();
    dst[i] = gt[i].cast<double>();
  }
  return umeyama(src, dst);
}

}  // namespace r3
