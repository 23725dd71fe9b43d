// Pose metrics (RRA/RTA/mAA) and point-cloud accuracy/completion.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Geometry>

#include "core/error.h"
#include "pipeline/evaluation/pointcloud_metrics.h"
#include "pipeline/evaluation/pose_metrics.h"
#include "pipeline/evaluation/synthetic_scene.h"
#include "pipeline/geometry/kd_tree3.h"

namespace r3 {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::vector<Rigid3d> gt_cams(int n) {
  std::vector<Rigid3d> out;
  for (const auto& world_from_cam : synthetic_camera_ring(n, 1.5, 0.0, Eigen::Vector3d::Zero()))
    out.push_back(world_from_cam.inverse());
  return out;
}

// Naive reference: geodesic angle from the trace.
double trace_angle_deg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1) / 2, -1.0, 1.0);
  return std::acos(c) * 180 / kPi;
}

TEST(PoseMetrics, PerfectAndSimilarityInvariant) {
  const auto gt = gt_cams(6);
  PoseMetrics m = compute_pose_metrics(gt, gt);
  EXPECT_EQ(m.num_pairs, 15u);
  EXPECT_EQ(m.rra5, 1.0);
  EXPECT_EQ(m.rta5, 1.0);
  EXPECT_EQ(m.maa30, 1.0);
  // Predicted world = similarity of the gt world: X_pred = s R X_gt + t.
  const double s = 3.5;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(4, -2, 9);
  std::vector<Rigid3d> pred;
  for (const auto& c : gt) {
    // cam_from_pred = cam_from_gt * gt_from_pred, with scale folded into the translation
    Rigid3d p;
    p.rotation = c.rotation * R.transpose();
    p.translation = s * c.translation - p.rotation * t;  // camera coords scaled by s
    pred.push_back(p);
  }
  const RelativePoseErrors e = relative_pose_errors(pred, gt);
  for (size_t k = 0; k < e.size(); ++k) {
    EXPECT_LT(e.rotation_deg[k], 1e-6);
    EXPECT_LT(e.translation_deg[k], 1e-6);
  }
  EXPECT_EQ(compute_pose_metrics(pred, gt).maa30, 1.0);
}

TEST(PoseMetrics, OneCameraRotatedFiveDegrees) {
  const int n = 6, bad = 2;
  const auto gt = gt_cams(n);
  auto pred = gt;
  // Rotate camera `bad` by 5 deg about its own centre.
  const Eigen::Matrix3d Rd = Eigen::AngleAxisd(5.0 * kPi / 180, Eigen::Vector3d(0.3, 1, 0.2).normalized()).toRotationMatrix();
  pred[bad].rotation = Rd * gt[bad].rotation;
  pred[bad].translation = Rd * gt[bad].translation;
  EXPECT_LT((camera_center(pred[bad]) - camera_center(gt[bad])).norm(), 1e-12);
  const RelativePoseErrors e = relative_pose_errors(pred, gt);
  ASSERT_EQ(e.size(), size_t(n * (n - 1) / 2));
  int affected = 0;
  for (size_t k = 0; k < e.size(); ++k) {
    const int i = e.first[k], j = e.second[k];
    ASSERT_LT(i, j);
    // Naive reference on the relative rotations R_j R_i^T.
    const Eigen::Matrix3d rg = gt[j].rotation * gt[i].rotation.transpose();
    const Eigen::Matrix3d rp = pred[j].rotation * pred[i].rotation.transpose();
    EXPECT_NEAR(e.rotation_deg[k], trace_angle_deg(rg, rp), 1e-5);
    if (i == bad || j == bad) {
      ++affected;
      EXPECT_NEAR(e.rotation_deg[k], 5.0, 1e-9);
    } else {
      EXPECT_LT(e.rotation_deg[k], 1e-6);
      EXPECT_LT(e.translation_deg[k], 1e-6);
    }
    // t_ij = R_j (c_i - c_j): unchanged when i is the rotated one, rotated by Rd when j is.
    if (i == bad) {
      EXPECT_LT(e.translation_deg[k], 1e-6);
    }
    if (j == bad) {
      const Eigen::Vector3d tg = gt[j].rotation * (camera_center(gt[i]) - camera_center(gt[j]));
      const double ang = std::acos(std::clamp(std::abs(tg.normalized().dot((Rd * tg).normalized())), 0.0, 1.0)) * 180 / kPi;
      EXPECT_NEAR(e.translation_deg[k], ang, 1e-5);
      EXPECT_LE(e.translation_deg[k], 5.0 + 1e-9);
    }
  }
  EXPECT_EQ(affected, n - 1);
  const double total = double(e.size());
  EXPECT_NEAR(relative_rotation_accuracy(e, 4.9), (total - (n - 1)) / total, 1e-12);
  EXPECT_NEAR(relative_rotation_accuracy(e, 5.1), 1.0, 1e-12);
  // mAA: the affected pairs have max error 5 (up to rounding), the others ~0.
  // Thresholds 1..4 miss them, 6..30 count them, 5 depends on the last ulp.
  const double maa = mean_average_accuracy(e);
  EXPECT_GE(maa, (30 * (total - (n - 1)) + 25 * (n - 1)) / (30 * total) - 1e-12);
  EXPECT_LE(maa, (30 * (total - (n - 1)) + 26 * (n - 1)) / (30 * total) + 1e-12);
}

// Naive mAA reference: numpy.histogram with integer bins 0..T (last bin closed), cumsum, mean.
double numpy_style_maa(const std::vector<double>& r, const std::vector<double>& t, int T) {
  std::vector<double> hist(size_t(T), 0.0);
  for (size_t k = 0; k < r.size(); ++k) {
    const double m = std::max(r[k], t[k]);
    if (m < 0 || m > T) continue;
    int b = int(std::floor(m));
    if (b == T) b = T - 1;
    hist[size_t(b)] += 1.0 / double(r.size());
  }
  double cum = 0, sum = 0;
  for (double h : hist) sum += (cum += h);
  return sum / T;
}

TEST(PoseMetrics, MeanAverageAccuracyMatchesHistogramDefinition) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 40);
  RelativePoseErrors e;
  for (int k = 0; k < 500; ++k) {
    e.first.push_back(0);
    e.second.push_back(1);
    e.rotation_deg.push_back(u(rng));
    e.translation_deg.push_back(u(rng) * 0.5);
  }
  // Edge values: exact integers, and exactly 30 (closed last bin).
  for (double v : {0.0, 1.0, 5.0, 29.0, 30.0, 30.0000001}) {
    e.first.push_back(0);
    e.second.push_back(1);
    e.rotation_deg.push_back(v);
    e.translation_deg.push_back(0.0);
  }
  EXPECT_NEAR(mean_average_accuracy(e, 30), numpy_style_maa(e.rotation_deg, e.translation_deg, 30), 1e-12);
  EXPECT_NEAR(mean_average_accuracy(e, 5), numpy_style_maa(e.rotation_deg, e.translation_deg, 5), 1e-12);
  const double rra10 = relative_rotation_accuracy(e, 10);
  size_t k10 = 0;
  for (double r : e.rotation_deg) k10 += r < 10;
  EXPECT_DOUBLE_EQ(rra10, double(k10) / double(e.size()));
}

TEST(PoseMetrics, TranslationSignAmbiguityAndInvalid) {
  const auto gt = gt_cams(3);
  // Mirror camera 1's centre through camera 0 so the baseline 0->1 flips.
  auto pred = gt;
  const Eigen::Vector3d c0 = camera_center(gt[0]), c1 = camera_center(gt[1]);
  const Eigen::Vector3d c1m = c0 - (c1 - c0);
  pred[1].translation = -(pred[1].rotation * c1m);
  const RelativePoseErrors e = relative_pose_errors(pred, gt);
  EXPECT_LT(e.translation_deg[0], 1e-6);  // pair (0,1): opposite direction counts as 0 (reference ambiguity)
  EXPECT_LT(e.rotation_deg[0], 1e-9);
  const bool valid[3] = {true, false, true};
  const RelativePoseErrors f = relative_pose_errors(gt, gt, valid);
  EXPECT_EQ(f.rotation_deg[0], 180.0);  // (0,1)
  EXPECT_EQ(f.rotation_deg[2], 180.0);  // (1,2)
  EXPECT_LT(f.rotation_deg[1], 1e-9);   // (0,2)
  EXPECT_THROW(relative_pose_errors(std::span<const Rigid3d>(gt).first(2), gt), Error);
}

// ---------------- point clouds ----------------

std::vector<Eigen::Vector3f> random_cloud(std::mt19937& rng, size_t n) {
  std::uniform_real_distribution<float> u(-1, 1);
  std::vector<Eigen::Vector3f> c(n);
  for (auto& p : c) p = Eigen::Vector3f(u(rng), 2 * u(rng), 0.3f * u(rng));
  return c;
}

TEST(KdTree3, MatchesBruteForce) {
  std::mt19937 rng(4);
  auto pts = random_cloud(rng, 3000);
  pts.push_back(pts[17]);  // duplicates are fine
  const KdTree3 tree(pts);
  const auto queries = random_cloud(rng, 700);
  for (const auto& q : queries) {
    double best = INFINITY;
    for (const auto& p : pts) best = std::min(best, (p.cast<double>() - q.cast<double>()).squaredNorm());
    double d2;
    const size_t idx = tree.nearest(q, &d2);
    ASSERT_EQ(d2, best);
    ASSERT_EQ((pts[idx].cast<double>() - q.cast<double>()).squaredNorm(), best);
  }
  EXPECT_THROW(KdTree3(std::vector<Eigen::Vector3f>{}).nearest(Eigen::Vector3f::Zero()), Error);
  std::vector<Eigen::Vector3f> bad{Eigen::Vector3f(NAN, 0, 0)};
  EXPECT_THROW(KdTree3 t(bad), Error);
}

TEST(PointCloudMetrics, KnownOffsetsAndSubsets) {
  // Grid with spacing 0.1; pred = grid shifted by 0.01: every nearest neighbour is the twin.
  std::vector<Eigen::Vector3f> gt, pred;
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j)
      for (int k = 0; k < 5; ++k) {
        gt.emplace_back(0.1f * i, 0.1f * j, 0.1f * k);
        pred.emplace_back(0.1f * i + 0.01f, 0.1f * j, 0.1f * k);
      }
  PointCloudMetrics m = accuracy_completion(pred, gt);
  EXPECT_NEAR(m.accuracy, 0.01, 1e-6);
  EXPECT_NEAR(m.completion, 0.01, 1e-6);
  EXPECT_NEAR(m.accuracy_median, 0.01, 1e-6);
  EXPECT_NEAR(m.chamfer, 0.01, 1e-6);
  // Pred = the half x < 1.0 of gt: accuracy 0 (every pred point is a gt point),
  // completion = mean over gt of the distance to the nearest kept point.
  std::vector<Eigen::Vector3f> half;
  for (const auto& p : gt)
    if (p.x() < 0.95f) half.push_back(p);
  m = accuracy_completion(half, gt);
  EXPECT_EQ(m.accuracy, 0.0);
  double naive = 0;
  for (const auto& g : gt) {
    double best = INFINITY;
    for (const auto& h : half) best = std::min(best, double((h - g).norm()));
    naive += best;
  }
  naive /= double(gt.size());
  EXPECT_NEAR(m.completion, naive, 1e-9);
  EXPECT_GT(m.completion, 0.1);
  EXPECT_EQ(m.num_pred, half.size());
  EXPECT_THROW(accuracy_completion({}, gt), Error);
}

TEST(PointCloudMetrics, AlignmentOnCameraCentresAndPoints) {
  const auto gt = gt_cams(5);
  const double s = 0.25;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(1.1, Eigen::Vector3d(0, 1, 1).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(1, 2, 3);
  // pred world = sim(gt world): X_pred = s R X_gt + t
  std::vector<Rigid3d> pred;
  for (const auto& c : gt) {
    Rigid3d p;
    p.rotation = c.rotation * R.transpose();
    p.translation = s * c.translation - p.rotation * t;
    pred.push_back(p);
  }
  const Similarity3d pred_to_gt = align_camera_centers(pred, gt);
  EXPECT_NEAR(pred_to_gt.scale, 1 / s, 1e-9);
  EXPECT_LT((pred_to_gt.rotation - R.transpose()).norm(), 1e-9);
  std::mt19937 rng(5);
  const auto cloud_gt = random_cloud(rng, 500);
  std::vector<float> cloud_pred;
  std::vector<Eigen::Vector3f> cloud_pred_v;
  for (const auto& g : cloud_gt) {
    const Eigen::Vector3d p = s * (R * g.cast<double>()) + t;
    cloud_pred_v.push_back(p.cast<float>());
    for (int k = 0; k < 3; ++k) cloud_pred.push_back(float(p[k]));
  }
  apply_similarity(pred_to_gt, cloud_pred);
  std::vector<Eigen::Vector3f> aligned;
  for (size_t i = 0; i < cloud_gt.size(); ++i)
    aligned.emplace_back(cloud_pred[i * 3], cloud_pred[i * 3 + 1], cloud_pred[i * 3 + 2]);
  const PointCloudMetrics m = accuracy_completion(aligned, cloud_gt);
  EXPECT_LT(m.accuracy, 1e-5);
  EXPECT_LT(m.completion, 1e-5);
  const Similarity3d by_points = align_points(cloud_pred_v, cloud_gt);
  EXPECT_NEAR(by_points.scale, 1 / s, 1e-5);
}

}  // namespace
}  // namespace r3
