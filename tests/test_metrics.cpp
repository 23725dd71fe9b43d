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
    // Naive reference on the relative rotations of E_i E_j^-1: R_i R_j^T.
    const Eigen::Matrix3d rg = gt[i].rotation * gt[j].rotation.transpose();
    const Eigen::Matrix3d rp = pred[i].rotation * pred[j].rotation.transpose();
    EXPECT_NEAR(e.rotation_deg[k], trace_angle_deg(rg, rp), 1e-5);
    if (i == bad || j == bad) {
      ++affected;
      EXPECT_NEAR(e.rotation_deg[k], 5.0, 1e-9);
    } else {
      EXPECT_LT(e.rotation_deg[k], 1e-6);
      EXPECT_LT(e.translation_deg[k], 1e-6);
    }
    // t_ij = R_i (c_j - c_i): unchanged when j is the rotated one, rotated by Rd when i is.
    if (j == bad) {
      EXPECT_LT(e.translation_deg[k], 1e-6);
    }
    if (i == bad) {
      const Eigen::Vector3d tg = gt[i].rotation * (camera_center(gt[j]) - camera_center(gt[i]));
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

// Independent reference of every pose metric: 4x4 matrices, E_i * E_j^-1 by a
// general inverse, errors by acos, accuracies by counting.
struct NaivePose {
  std::vector<double> rot, trans;
};
NaivePose naive_pose_errors(const std::vector<Rigid3d>& pred, const std::vector<Rigid3d>& gt, const std::vector<bool>& ok) {
  NaivePose out;
  for (size_t i = 0; i < gt.size(); ++i)
    for (size_t j = i + 1; j < gt.size(); ++j) {
      if (!ok[i] || !ok[j] || !pred[i].matrix().allFinite() || !pred[j].matrix().allFinite()) {
        out.rot.push_back(180);
        out.trans.push_back(180);
        continue;
      }
      const Eigen::Matrix4d g = gt[i].matrix() * gt[j].matrix().inverse();
      const Eigen::Matrix4d p = pred[i].matrix() * pred[j].matrix().inverse();
      out.rot.push_back(trace_angle_deg(g.topLeftCorner<3, 3>(), p.topLeftCorner<3, 3>()));
      const Eigen::Vector3d tg = g.topRightCorner<3, 1>(), tp = p.topRightCorner<3, 1>();
      const double th = std::acos(std::clamp(tg.dot(tp) / (tg.norm() * tp.norm()), -1.0, 1.0)) * 180 / kPi;
      out.trans.push_back(std::min(th, 180 - th));
    }
  return out;
}
double naive_fraction(const std::vector<double>& v, double tau) {
  double k = 0;
  for (double x : v) k += x < tau;
  return k / double(v.size());
}

TEST(PoseMetrics, EveryThresholdMatchesNaiveReferenceOnPerturbedPoses) {
  // 7 cameras (21 pairs, odd), each perturbed by a different rotation (0..40 deg)
  // and centre offset (6.3 k deg: no error lands on an integer mAA threshold),
  // one with a NaN pose and one marked invalid.
  const int n = 7;
  const auto gt = gt_cams(n);
  std::vector<Rigid3d> pred = gt;
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0, 1);
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    const Eigen::Matrix3d Rd = Eigen::AngleAxisd((6.3 * k) * kPi / 180, axis).toRotationMatrix();
    const Eigen::Vector3d c = camera_center(gt[size_t(k)]) + 0.05 * k * Eigen::Vector3d(g(rng), g(rng), g(rng));
    pred[size_t(k)].rotation = Rd * gt[size_t(k)].rotation;
    pred[size_t(k)].translation = -(pred[size_t(k)].rotation * c);
  }
  pred[3].rotation(1, 1) = NAN;  // a NaN pose: a failure even without a mask
  std::vector<bool> ok(size_t(n), true);
  ok[5] = false;
  const bool mask[n] = {true, true, true, true, true, false, true};
  const NaivePose ref = naive_pose_errors(pred, gt, ok);
  const RelativePoseErrors e = relative_pose_errors(pred, gt, mask);
  ASSERT_EQ(e.size(), ref.rot.size());
  for (size_t k = 0; k < e.size(); ++k) {
    EXPECT_NEAR(e.rotation_deg[k], ref.rot[k], 1e-6) << "pair " << k;
    EXPECT_NEAR(e.translation_deg[k], ref.trans[k], 1e-6) << "pair " << k;
  }
  EXPECT_EQ(e.num_failed, size_t(6 + 5));  // pairs with camera 3 or 5: 6 + 6 - 1
  const PoseMetrics m = compute_pose_metrics(pred, gt, mask);
  EXPECT_EQ(m.num_failed_pairs, 11u);
  EXPECT_DOUBLE_EQ(m.rra5, naive_fraction(ref.rot, 5));
  EXPECT_DOUBLE_EQ(m.rra10, naive_fraction(ref.rot, 10));
  EXPECT_DOUBLE_EQ(m.rra15, naive_fraction(ref.rot, 15));
  EXPECT_DOUBLE_EQ(m.rra30, naive_fraction(ref.rot, 30));
  EXPECT_DOUBLE_EQ(m.rta5, naive_fraction(ref.trans, 5));
  EXPECT_DOUBLE_EQ(m.rta10, naive_fraction(ref.trans, 10));
  EXPECT_DOUBLE_EQ(m.rta15, naive_fraction(ref.trans, 15));
  EXPECT_DOUBLE_EQ(m.rta30, naive_fraction(ref.trans, 30));
  EXPECT_NEAR(m.maa30, numpy_style_maa(ref.rot, ref.trans, 30), 1e-12);
  // The perturbations spread the errors over the thresholds: the metrics differ.
  EXPECT_LT(m.rra5, m.rra30);
  EXPECT_GT(m.rra30, 0.0);
  EXPECT_LT(m.rra30, 1.0);
}

TEST(PoseMetrics, PureScalePredictionPassesAfterAlignment) {
  const auto gt = gt_cams(5);
  std::vector<Rigid3d> pred = gt;
  for (auto& p : pred) p.translation *= 4.0;  // world scaled by 4 about the origin
  const PoseMetrics m = compute_pose_metrics(pred, gt);
  EXPECT_EQ(m.rra5, 1.0);
  EXPECT_EQ(m.rta5, 1.0);
  EXPECT_EQ(m.maa30, 1.0);
  const AbsoluteTrajectoryError ate = absolute_trajectory_error(pred, gt);
  EXPECT_LT(ate.rmse, 1e-9);
  EXPECT_NEAR(ate.gt_from_pred.scale, 0.25, 1e-12);
  EXPECT_EQ(ate.num_cameras, 5u);
}

TEST(PoseMetrics, AteOfAnOffsetNoSimilarityCanExplain) {
  // Square of centres in z = 0; offsets +d, +d, -d, -d along z on (+-1, 0), (0, +-1):
  // the cross-covariance gains nothing from them (rotation I, translation 0),
  // while the predicted spread grows to 1 + d^2: Umeyama's scale is 1 / (1 + d^2)
  // and the RMSE sqrt((s - 1)^2 + s^2 d^2) = d / sqrt(1 + d^2), exactly.
  const double d = 0.125;
  const Eigen::Vector3d centres[4] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}};
  const double sign[4] = {1, 1, -1, -1};
  std::vector<Rigid3d> gt(4), pred(4);
  for (int k = 0; k < 4; ++k) {
    gt[size_t(k)].translation = -centres[k];
    pred[size_t(k)].translation = -(centres[k] + Eigen::Vector3d(0, 0, sign[k] * d));
  }
  const AbsoluteTrajectoryError ate = absolute_trajectory_error(pred, gt);
  EXPECT_NEAR(ate.rmse, d / std::sqrt(1 + d * d), 1e-12);
  EXPECT_NEAR(ate.gt_from_pred.scale, 1 / (1 + d * d), 1e-12);
  EXPECT_LT((ate.gt_from_pred.rotation - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  // A missing camera is left out of the RMSE and counted.
  const bool mask[4] = {true, true, true, false};
  const AbsoluteTrajectoryError part = absolute_trajectory_error(pred, gt, mask);
  EXPECT_EQ(part.num_cameras, 3u);
  EXPECT_EQ(part.num_invalid, 1u);
  const bool one[4] = {true, false, false, false};
  EXPECT_THROW(absolute_trajectory_error(pred, gt, one), Error);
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
