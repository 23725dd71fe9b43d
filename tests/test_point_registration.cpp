// Voxel downsampling and point-to-point ICP (pipeline/geometry), against
// brute-force references and known transforms.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>
#include <tuple>
#include <vector>

#include <Eigen/Geometry>

#include "core/error.h"
#include "core/invalid_setting.h"
#include "pipeline/geometry/icp.h"
#include "pipeline/geometry/voxel_downsample.h"

namespace r3 {
namespace {

// Points on three orthogonal planes (a corner), so ICP is well constrained.
std::vector<Eigen::Vector3f> corner_cloud(std::mt19937& rng, size_t n) {
  std::uniform_real_distribution<float> u(0, 1);
  std::vector<Eigen::Vector3f> c(n);
  for (size_t i = 0; i < n; ++i) {
    const float a = u(rng), b = u(rng);
    switch (i % 3) {
      case 0: c[i] = {a, b, 0}; break;
      case 1: c[i] = {a, 0, b}; break;
      default: c[i] = {0, 0.7f * a, 1.3f * b}; break;
    }
  }
  return c;
}

TEST(VoxelDownsample, MatchesNaiveCentroidsPerVoxel) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1.3f, 2.1f);
  std::vector<Eigen::Vector3f> pts(4001);
  for (auto& p : pts) p = {u(rng), u(rng), 0.5f * u(rng)};
  const double voxel = 0.37;
  const auto out = voxel_downsample(pts, voxel);
  // Naive: a map from integer cell to (sum, count), in double.
  std::map<std::tuple<long, long, long>, std::pair<Eigen::Vector3d, int>> cells;
  for (const auto& p : pts) {
    auto key = std::make_tuple(long(std::floor(p.x() / voxel)), long(std::floor(p.y() / voxel)),
                               long(std::floor(p.z() / voxel)));
    auto& c = cells[key];
    if (c.second == 0) c.first.setZero();
    c.first += p.cast<double>();
    ++c.second;
  }
  ASSERT_EQ(out.size(), cells.size());
  // Every output point is the centroid of one cell, each cell once.
  std::map<std::tuple<long, long, long>, int> seen;
  for (const auto& q : out) {
    auto key = std::make_tuple(long(std::floor(q.x() / voxel)), long(std::floor(q.y() / voxel)),
                               long(std::floor(q.z() / voxel)));
    ASSERT_TRUE(cells.count(key));
    const auto& c = cells[key];
    EXPECT_LT((q.cast<double>() - c.first / c.second).norm(), 1e-5);
    EXPECT_EQ(++seen[key], 1);
  }
  EXPECT_LT(out.size(), pts.size());
  EXPECT_THROW(voxel_downsample(pts, 0), Error);
  EXPECT_THROW(voxel_downsample(pts, 1e-9), Error);  // more than 2^21 cells along an axis
  std::vector<Eigen::Vector3f> bad = pts;
  bad[7].y() = NAN;
  EXPECT_THROW(voxel_downsample(bad, voxel), Error);
  EXPECT_TRUE(voxel_downsample({}, voxel).empty());
}

TEST(Icp, RecoversASmallRigidMotion) {
  std::mt19937 rng(2);
  const auto target = corner_cloud(rng, 6001);
  // source = motion^-1 (target): ICP must find the motion back.
  Similarity3d motion;
  motion.rotation = Eigen::AngleAxisd(0.06, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  motion.translation = Eigen::Vector3d(0.03, -0.02, 0.04);
  const Similarity3d inv = motion.inverse();
  std::vector<Eigen::Vector3f> source;
  for (const auto& p : target) source.push_back((inv * p.cast<double>()).cast<float>());
  IcpOptions opt;
  opt.max_distance = 0.2;
  opt.max_iterations = 60;
  opt.tolerance = 1e-9;
  const IcpResult r = icp_point_to_point(source, target, Similarity3d{}, opt);
  EXPECT_LT((r.target_from_source.rotation - motion.rotation).norm(), 1e-4);
  EXPECT_LT((r.target_from_source.translation - motion.translation).norm(), 1e-4);
  EXPECT_EQ(r.target_from_source.scale, 1.0);
  EXPECT_LT(r.inlier_rmse, 1e-4);
  EXPECT_GT(r.iterations, 1);
  EXPECT_TRUE(r.converged);
  EXPECT_NEAR(r.final_inlier_fraction, 1.0, 1e-12);
  // Zero iterations: the initial transform, untouched.
  opt.max_iterations = 0;
  const IcpResult none = icp_point_to_point(source, target, Similarity3d{}, opt);
  EXPECT_EQ(none.iterations, 0);
  EXPECT_TRUE(none.target_from_source.rotation.isIdentity());
  EXPECT_GT(none.inlier_rmse, 0.01);
}

TEST(Icp, KeepsTheInitialScaleInRigidModeAndRefinesItOtherwise) {
  std::mt19937 rng(3);
  const auto target = corner_cloud(rng, 3001);
  std::vector<Eigen::Vector3f> source;
  for (const auto& p : target) source.push_back(p * 0.5f + Eigen::Vector3f(0.01f, 0, 0));
  Similarity3d initial;
  initial.scale = 2.0;  // exact scale, translation off by 0.02
  IcpOptions opt;
  opt.max_distance = 0.1;
  opt.max_iterations = 50;
  opt.tolerance = 1e-10;
  const IcpResult rigid = icp_point_to_point(source, target, initial, opt);
  EXPECT_EQ(rigid.target_from_source.scale, 2.0);
  EXPECT_LT((rigid.target_from_source.translation - Eigen::Vector3d(-0.02, 0, 0)).norm(), 1e-4);
  opt.estimate_scale = true;
  initial.scale = 1.95;
  const IcpResult sim = icp_point_to_point(source, target, initial, opt);
  EXPECT_NEAR(sim.target_from_source.scale, 2.0, 1e-4);
}

TEST(Icp, BadOptionsAndInputsAreRefused) {
  std::vector<Eigen::Vector3f> a{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, empty;
  IcpOptions opt;
  opt.max_distance = 0;
  try {
    icp_point_to_point(a, a, Similarity3d{}, opt);
    FAIL() << "no error";
  } catch (const InvalidSetting& e) {
    EXPECT_EQ(e.setting(), "icp_threshold");
  }
  opt.max_distance = 1;
  opt.max_iterations = -1;
  EXPECT_THROW(icp_point_to_point(a, a, Similarity3d{}, opt), InvalidSetting);
  opt.max_iterations = 5;
  EXPECT_THROW(icp_point_to_point(empty, a, Similarity3d{}, opt), Error);
  auto bad = a;
  bad[1].x() = INFINITY;
  EXPECT_THROW(icp_point_to_point(bad, a, Similarity3d{}, opt), Error);
  EXPECT_THROW(icp_point_to_point(a, bad, Similarity3d{}, opt), Error);
}

}  // namespace
}  // namespace r3
