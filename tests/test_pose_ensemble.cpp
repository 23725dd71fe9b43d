// The K-root ensemble's pose fusion (pose_ensemble.h) and the rotation mean
// it uses (rotation_averaging.h), on synthetic cameras: K copies of a known
// camera set, each under its own random similarity, with noise that grows with
// the image's depth in that copy's tree.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <Eigen/Geometry>

#include "core/error.h"
#include "pipeline/geometry/rotation_averaging.h"
#include "pipeline/geometry/similarity_alignment.h"
#include "pipeline/large_scene/pose_ensemble.h"

using namespace r3;

namespace {

Eigen::Matrix3d random_rotation(std::mt19937& rng, double max_angle = M_PI) {
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(0, max_angle);
  Eigen::Vector3d axis(g(rng), g(rng), g(rng));
  return so3_exp(axis.normalized() * u(rng));
}

Similarity3d random_similarity(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-3, 3);
  Similarity3d s;
  s.rotation = random_rotation(rng);
  s.scale = std::exp(u(rng) / 3);
  s.translation = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return s;
}

double angle_between(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) { return so3_log(a.transpose() * b).norm(); }

struct Scene {
  std::vector<Rigid3d> truth;  // world_from_cam
  std::vector<EnsembleRun> runs;
  std::vector<Similarity3d> run_from_world;  // each copy's frame
};

// n cameras on a wavy ring looking inward; run k rooted at roots[k] along the
// chain (depth |i - root|), its poses noisy by sigma * depth and expressed in a
// random frame.
Scene make_scene(int n, const std::vector<int>& roots, double sigma_rot, double sigma_pos, uint64_t seed) {
  std::mt19937 rng{static_cast<unsigned>(seed)};
  std::normal_distribution<double> g(0, 1);
  Scene s;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    const Eigen::Vector3d c(3 * std::cos(a), 0.4 * std::sin(3 * a), 3 * std::sin(a));
    const Eigen::Vector3d z = (-c).normalized(), x = z.cross(Eigen::Vector3d::UnitY()).normalized(), y = z.cross(x);
    Rigid3d p;
    p.rotation.col(0) = x;
    p.rotation.col(1) = y;
    p.rotation.col(2) = z;
    p.translation = c;
    s.truth.push_back(p);
  }
  for (int root : roots) {
    const Similarity3d frame = random_similarity(rng);  // run_from_world
    EnsembleRun run;
    for (int i = 0; i < n; ++i) {
      const int d = std::abs(i - root);
      const Eigen::Matrix3d noise_r = so3_exp(sigma_rot * d * Eigen::Vector3d(g(rng), g(rng), g(rng)));
      const Eigen::Vector3d noisy_c = s.truth[size_t(i)].translation + sigma_pos * d * Eigen::Vector3d(g(rng), g(rng), g(rng));
      Rigid3d p;
      p.rotation = frame.rotation * noise_r * s.truth[size_t(i)].rotation;
      p.translation = frame * noisy_c;
      run.world_from_cam.push_back(p);
      run.has_pose.push_back(1);
      run.depth.push_back(d);
    }
    s.runs.push_back(run);
    s.run_from_world.push_back(frame);
  }
  return s;
}

struct PoseError {
  double centre_rms = 0, rotation_mean = 0;
};

// Errors after the best similarity onto the truth (Umeyama on the centres).
PoseError error_to_truth(const std::vector<Rigid3d>& poses, const std::vector<char>& has, const std::vector<Rigid3d>& truth) {
  std::vector<Eigen::Vector3d> src, dst;
  for (size_t i = 0; i < poses.size(); ++i)
    if (has[i]) {
      src.push_back(poses[i].translation);
      dst.push_back(truth[i].translation);
    }
  const Similarity3d s = umeyama(src, dst);
  PoseError e;
  int count = 0;
  for (size_t i = 0; i < poses.size(); ++i) {
    if (!has[i]) continue;
    e.centre_rms += (s * poses[i].translation - truth[i].translation).squaredNorm();
    e.rotation_mean += angle_between(s.rotation * poses[i].rotation, truth[i].rotation);
    ++count;
  }
  e.centre_rms = std::sqrt(e.centre_rms / count);
  e.rotation_mean /= count;
  return e;
}

}  // namespace

TEST(RotationAveraging, LogExpRoundTrip) {
  std::mt19937 rng(1);
  for (int t = 0; t < 200; ++t) {
    const Eigen::Matrix3d r = random_rotation(rng);
    EXPECT_LT((so3_exp(so3_log(r)) - r).norm(), 1e-12);
  }
  const Eigen::Matrix3d half_turn = Eigen::AngleAxisd(M_PI - 1e-9, Eigen::Vector3d(1, 2, 2).normalized()).toRotationMatrix();
  EXPECT_NEAR(so3_log(half_turn).norm(), M_PI - 1e-9, 1e-9);
  EXPECT_LT(so3_log(Eigen::Matrix3d::Identity()).norm(), 1e-300);
}

TEST(RotationAveraging, WeightedMeanAboutOneAxisIsTheMeanAngle) {
  const Eigen::Vector3d axis = Eigen::Vector3d(0.3, -1, 0.5).normalized();
  const std::vector<double> angles{0.1, 0.7, -0.4, 1.1}, w{1, 3, 0.5, 2};
  std::vector<Eigen::Matrix3d> rs;
  double mean = 0, total = 0;
  for (size_t k = 0; k < angles.size(); ++k) {
    rs.push_back(so3_exp(angles[k] * axis));
    mean += w[k] * angles[k];
    total += w[k];
  }
  EXPECT_LT(angle_between(weighted_rotation_mean(rs, w), so3_exp(mean / total * axis)), 1e-12);
}

TEST(RotationAveraging, MeanMinimisesTheGeodesicCost) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(0.1, 2);
  for (int t = 0; t < 20; ++t) {
    const Eigen::Matrix3d centre = random_rotation(rng);
    std::vector<Eigen::Matrix3d> rs;
    std::vector<double> w;
    for (int k = 0; k < 3 + t % 5; ++k) {
      rs.push_back(centre * random_rotation(rng, 0.6));
      w.push_back(u(rng));
    }
    const Eigen::Matrix3d m = weighted_rotation_mean(rs, w);
    // First-order optimality, and lower than every small perturbation.
    Eigen::Vector3d grad = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < rs.size(); ++k) grad += w[k] * so3_log(m.transpose() * rs[k]);
    EXPECT_LT(grad.norm(), 1e-10);
    const double cost = rotation_mean_cost(m, rs, w);
    for (int p = 0; p < 6; ++p) {
      Eigen::Vector3d dv = Eigen::Vector3d::Zero();
      dv[p % 3] = p < 3 ? 1e-3 : -1e-3;
      EXPECT_GT(rotation_mean_cost(m * so3_exp(dv), rs, w), cost);
    }
  }
  std::vector<Eigen::Matrix3d> one{random_rotation(rng)};
  std::vector<double> w1{0.7};
  EXPECT_EQ(weighted_rotation_mean(one, w1), one[0]);
  EXPECT_THROW(weighted_rotation_mean(one, std::vector<double>{-1.0}), Error);
  EXPECT_THROW(weighted_rotation_mean(one, std::vector<double>{0.0}), Error);
}

TEST(PoseEnsemble, CloserToTheTruthThanEverySingleRun) {
  for (uint64_t seed : {1u, 2u, 3u}) {
    const Scene s = make_scene(25, {12, 0, 24}, 0.01, 0.02, seed);
    const PoseEnsemble e = solve_pose_ensemble(s.runs);
    EXPECT_TRUE(e.converged);
    EXPECT_GT(e.iterations, 0);
    EXPECT_LT(e.objective, e.initial_objective);
    const PoseError mine = error_to_truth(e.world_from_cam, e.has_pose, s.truth);
    for (size_t k = 0; k < s.runs.size(); ++k) {
      const PoseError single = error_to_truth(s.runs[k].world_from_cam, s.runs[k].has_pose, s.truth);
      EXPECT_LT(mine.centre_rms, single.centre_rms) << "run " << k << ", seed " << seed;
      EXPECT_LT(mine.rotation_mean, single.rotation_mean) << "run " << k << ", seed " << seed;
    }
    // The gauge: the ensemble's world is run 0's.
    EXPECT_EQ(e.world_from_run[0].scale, 1.0);
    EXPECT_EQ(e.world_from_run[0].rotation, Eigen::Matrix3d::Identity());
    // The similarities recovered: run k's frame back into run 0's.
    for (size_t k = 1; k < s.runs.size(); ++k) {
      const Eigen::Matrix4d expected = s.run_from_world[0].matrix() * s.run_from_world[k].inverse().matrix();
      EXPECT_LT((e.world_from_run[k].matrix() - expected).norm(), 0.05 * expected.norm()) << "run " << k;
    }
  }
}

TEST(PoseEnsemble, OneRunIsReturnedUnchanged) {
  const Scene s = make_scene(9, {4}, 0.02, 0.02, 7);
  const PoseEnsemble e = solve_pose_ensemble(s.runs);
  EXPECT_EQ(e.iterations, 0);
  for (size_t i = 0; i < s.truth.size(); ++i) {
    EXPECT_EQ(e.world_from_cam[i].rotation, s.runs[0].world_from_cam[i].rotation);
    EXPECT_EQ(e.world_from_cam[i].translation, s.runs[0].world_from_cam[i].translation);
  }
}

TEST(PoseEnsemble, DoesNotDependOnTheCopiesFrames) {
  const Scene s = make_scene(17, {8, 0, 16}, 0.01, 0.02, 11);
  const PoseEnsemble e = solve_pose_ensemble(s.runs);
  std::mt19937 rng(5);
  // Runs 1 and 2 under other similarities: the same global poses.
  Scene moved = s;
  for (size_t k = 1; k < moved.runs.size(); ++k) {
    const Similarity3d extra = random_similarity(rng);
    for (auto& p : moved.runs[k].world_from_cam) p = {extra.rotation * p.rotation, extra * p.translation};
  }
  const PoseEnsemble f = solve_pose_ensemble(moved.runs);
  for (size_t i = 0; i < s.truth.size(); ++i) {
    EXPECT_LT(angle_between(e.world_from_cam[i].rotation, f.world_from_cam[i].rotation), 1e-7) << i;
    EXPECT_LT((e.world_from_cam[i].translation - f.world_from_cam[i].translation).norm(), 1e-7) << i;
  }
  EXPECT_NEAR(f.objective, e.objective, 1e-8 * e.objective);
  // Run 0 (the gauge) under a similarity G: the solution is G applied to it
  // (the rotation terms are scale-free, so only a rigid G leaves the objective
  // as it was; a scale changes only the translation units).
  Scene rigid = s;
  Similarity3d G = random_similarity(rng);
  G.scale = 1;
  for (auto& p : rigid.runs[0].world_from_cam) p = {G.rotation * p.rotation, G * p.translation};
  const PoseEnsemble h = solve_pose_ensemble(rigid.runs);
  for (size_t i = 0; i < s.truth.size(); ++i) {
    EXPECT_LT(angle_between(G.rotation * e.world_from_cam[i].rotation, h.world_from_cam[i].rotation), 1e-7) << i;
    EXPECT_LT((G * e.world_from_cam[i].translation - h.world_from_cam[i].translation).norm(), 1e-7) << i;
  }
}

TEST(PoseEnsemble, ImagesMissingInSomeRuns) {
  Scene s = make_scene(25, {12, 0, 24}, 0.01, 0.02, 21);
  s.runs[0].has_pose[3] = 0;
  s.runs[1].has_pose[10] = s.runs[2].has_pose[10] = 0;
  for (auto& run : s.runs) run.has_pose[20] = 0;  // no pose anywhere
  s.runs[0].world_from_cam[3].translation.setConstant(NAN);  // never read when missing
  const PoseEnsemble e = solve_pose_ensemble(s.runs);
  for (size_t i = 0; i < s.truth.size(); ++i) EXPECT_EQ(e.has_pose[i], i == 20 ? 0 : 1) << i;
  const PoseError mine = error_to_truth(e.world_from_cam, e.has_pose, s.truth);
  for (size_t k = 0; k < s.runs.size(); ++k) {
    const PoseError single = error_to_truth(s.runs[k].world_from_cam, s.runs[k].has_pose, s.truth);
    EXPECT_LT(mine.centre_rms, single.centre_rms) << "run " << k;
  }
  // Image 3 (missing in run 0, the gauge) still lands on the truth after the
  // same alignment as the others.
  std::vector<Eigen::Vector3d> src, dst;
  for (size_t i = 0; i < s.truth.size(); ++i)
    if (e.has_pose[i] && i != 3) {
      src.push_back(e.world_from_cam[i].translation);
      dst.push_back(s.truth[i].translation);
    }
  const Similarity3d align = umeyama(src, dst);
  EXPECT_LT((align * e.world_from_cam[3].translation - s.truth[3].translation).norm(), 0.2);
  // A run sharing no posed image with the others cannot be placed: it is left
  // out, and its images have no pose unless another placed run has one.
  Scene lonely = make_scene(9, {0, 4, 8}, 0.0, 0.0, 3);
  for (int i = 0; i < 3; ++i) lonely.runs[1].has_pose[size_t(i)] = 0;
  for (int i = 3; i < 9; ++i) lonely.runs[0].has_pose[size_t(i)] = 0;
  for (int i = 0; i < 9; ++i) lonely.runs[2].has_pose[size_t(i)] = i == 8;  // only image 8, posed nowhere else... 
  lonely.runs[2].has_pose[2] = 1;                                            // ... and image 2, shared with run 0
  // Run 1 shares only image 8 with run 2, which run 0 places through image 2:
  // run 1 is placed after run 2.
  const PoseEnsemble chained = solve_pose_ensemble(lonely.runs);
  EXPECT_EQ(chained.used, (std::vector<char>{1, 1, 1}));
  for (int i = 0; i < 9; ++i) EXPECT_EQ(chained.has_pose[size_t(i)], 1) << i;
  EXPECT_LT(chained.objective, 1e-16);
  // Without image 8 run 1 shares nothing: left out, images 3..7 unposed.
  lonely.runs[1].has_pose[8] = 0;
  const PoseEnsemble l = solve_pose_ensemble(lonely.runs);
  EXPECT_EQ(l.used, (std::vector<char>{1, 0, 1}));
  for (int i = 0; i < 9; ++i) EXPECT_EQ(l.has_pose[size_t(i)], i < 3 || i == 8 ? 1 : 0) << i;
  EXPECT_LT(l.objective, 1e-16);
}

TEST(PoseEnsemble, ExactCopiesAreFusedExactly) {
  // Without noise every run is the truth in its own frame: the objective goes to 0.
  const Scene s = make_scene(12, {0, 6, 11}, 0.0, 0.0, 9);
  const PoseEnsemble e = solve_pose_ensemble(s.runs);
  EXPECT_LT(e.objective, 1e-16);
  const PoseError err = error_to_truth(e.world_from_cam, e.has_pose, s.truth);
  EXPECT_LT(err.centre_rms, 1e-9);
  EXPECT_LT(err.rotation_mean, 1e-9);
}
