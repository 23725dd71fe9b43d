// Synthetic scene (exact ray casting) and PnP pose recovery on its pointmaps.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/error.h"
#include "model/checkpoint/safetensors.h"
#include "pipeline/evaluation/pose_metrics.h"
#include "pipeline/evaluation/synthetic_scene.h"
#include "pipeline/geometry/pnp.h"
#include "tests/support/golden.h"

namespace r3 {
namespace {

constexpr int kW = 96, kH = 72;
constexpr double kFocal = 80.0;

std::vector<SyntheticView> render_ring(int n) {
  const SyntheticScene scene = SyntheticScene::make_default();
  const auto poses = synthetic_camera_ring(n, 1.7, 0.1, Eigen::Vector3d(0, 0, 0));
  std::vector<SyntheticView> views;
  for (const auto& p : poses) views.push_back(render_synthetic_view(scene, PinholeCamera::from_focal(kW, kH, kFocal), p));
  return views;
}

TEST(SyntheticScene, PointmapsAreExactRayHits) {
  const SyntheticScene scene = SyntheticScene::make_default();
  const auto views = render_ring(3);
  for (const auto& v : views) {
    const Rigid3d cam_from_world = v.cam_from_world();
    int on_box = 0, on_sphere = 0;
    for (int y = 0; y < kH; ++y) {
      for (int x = 0; x < kW; ++x) {
        const size_t p = size_t(y) * kW + x;
        const Eigen::Vector3d pw(v.xyz_world[p * 3], v.xyz_world[p * 3 + 1], v.xyz_world[p * 3 + 2]);
        const Eigen::Vector3d pc = cam_from_world * pw;
        // Projects back onto its own pixel centre.
        ASSERT_GT(pc.z(), 0);
        const Eigen::Vector2d uv = v.camera.project(pc);
        ASSERT_NEAR(uv.x(), x, 2e-4);
        ASSERT_NEAR(uv.y(), y, 2e-4);
        ASSERT_NEAR(v.depth[p], pc.z(), 1e-5 * pc.z());
        ASSERT_NEAR(v.xyz_cam[p * 3 + 2], pc.z(), 1e-5 * pc.z());
        // Lies on the surface it reports.
        if (v.surface[p] >= 0) {
          const auto& s = scene.spheres[size_t(v.surface[p])];
          ASSERT_NEAR((pw - s.center).norm(), s.radius, 1e-5);
          ++on_sphere;
        } else {
          const int face = -1 - v.surface[p], axis = face / 2;
          const double plane = face % 2 ? scene.box_max[axis] : scene.box_min[axis];
          ASSERT_NEAR(pw[axis], plane, 1e-5);
          ++on_box;
        }
      }
    }
    EXPECT_GT(on_sphere, 100);  // spheres are in view
    EXPECT_GT(on_box, 100);
  }
  // The camera must be inside the box.
  EXPECT_THROW(render_synthetic_view(scene, PinholeCamera::from_focal(8, 8, 8),
                                     look_at(Eigen::Vector3d(5, 0, 0), Eigen::Vector3d(0, 0, 0))),
               Error);
}

// Naive focal reference (the first step of the official estimator, without
// Weiszfeld): f = mean(r.p) / mean(r.r) with r = (X/Z, Y/Z), p = (x - W/2, y - H/2).
// On exact camera-frame pointmaps it must return the rendering focal.
TEST(SyntheticScene, FocalConsistentWithCameraPointmap) {
  const auto views = render_ring(2);
  for (const auto& v : views) {
    double rp = 0, rr = 0;
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        const size_t p = size_t(y) * kW + x;
        const double rx = v.xyz_cam[p * 3] / v.xyz_cam[p * 3 + 2], ry = v.xyz_cam[p * 3 + 1] / v.xyz_cam[p * 3 + 2];
        rp += rx * (x - kW / 2.0) + ry * (y - kH / 2.0);
        rr += rx * rx + ry * ry;
      }
    EXPECT_NEAR(rp / rr, kFocal, 1e-4 * kFocal);
  }
}

TEST(Pnp, RecoversPosesFromExactPointmaps) {
  const SyntheticScene scene = SyntheticScene::make_default();
  const auto views = render_ring(6);
  std::vector<float> conf(size_t(kW) * kH, 10.0f);
  std::vector<PointmapView> pm;
  for (const auto& v : views) pm.push_back(v.view(conf));
  const auto results = solve_pnp_all(pm, kFocal);
  ASSERT_EQ(results.size(), views.size());
  for (size_t i = 0; i < views.size(); ++i) {
    const PnpResult& r = results[i];
    ASSERT_TRUE(r.ok) << r.reason;
    EXPECT_TRUE(r.reason.empty());
    EXPECT_EQ(r.num_points, kW * kH);
    EXPECT_EQ(r.num_inliers, kW * kH);  // exact data: every point is an inlier
    const Rigid3d gt = views[i].cam_from_world();
    EXPECT_LT(rotation_angle_deg(r.cam_from_world.rotation, gt.rotation), 0.01) << i;
    EXPECT_LT((camera_center(r.cam_from_world) - camera_center(gt)).norm(), 1e-4 * scene.extent()) << i;
    EXPECT_LT((r.cam_from_world.translation - gt.translation).norm(), 1e-4 * scene.extent()) << i;
    // world_from_cam is the inverse (the official stored "pose").
    EXPECT_LT((r.world_from_cam.matrix() * r.cam_from_world.matrix() - Eigen::Matrix4d::Identity()).norm(), 1e-12);
    EXPECT_LT((r.world_from_cam.translation - views[i].world_from_cam.translation).norm(), 1e-4 * scene.extent());
  }
}

TEST(Pnp, ConfidenceMaskIsStrictAndRansacRejectsOutliers) {
  const SyntheticScene scene = SyntheticScene::make_default();
  auto v = render_ring(1)[0];
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-3, 3);
  std::vector<float> conf(size_t(kW) * kH);
  int expected = 0;
  for (size_t p = 0; p < conf.size(); ++p) {
    const int kind = int(p % 10);
    if (kind < 3) {
      conf[p] = 6.0f;  // exactly at the threshold: excluded (raw conf > 6)
      for (int k = 0; k < 3; ++k) v.xyz_world[p * 3 + k] = u(rng);  // garbage; must not be used
    } else if (kind < 5) {
      conf[p] = 7.0f;  // confident outliers: RANSAC (5 px) must reject them
      for (int k = 0; k < 3; ++k) v.xyz_world[p * 3 + k] = u(rng);
      ++expected;
    } else {
      conf[p] = 6.5f;
      ++expected;
    }
  }
  const PnpResult r = solve_pnp_pointmap(v.view(conf), kFocal);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_EQ(r.num_points, expected);
  EXPECT_LT(r.num_inliers, expected);
  EXPECT_GT(r.num_inliers, expected / 2);
  const Rigid3d gt = v.cam_from_world();
  EXPECT_LT(rotation_angle_deg(r.cam_from_world.rotation, gt.rotation), 0.01);
  EXPECT_LT((camera_center(r.cam_from_world) - camera_center(gt)).norm(), 1e-4 * scene.extent());
  // Changing the threshold changes the set.
  PnpOptions opts;
  opts.min_conf = 6.6;
  EXPECT_EQ(solve_pnp_pointmap(v.view(conf), kFocal, opts).num_points, int(conf.size() / 10 * 2));
}

TEST(Pnp, FailuresAreReportedNotIdentity) {
  auto v = render_ring(1)[0];
  const size_t npix = size_t(kW) * kH;
  // No confident pixel.
  std::vector<float> low(npix, 5.0f);
  PnpResult r = solve_pnp_pointmap(v.view(low), kFocal);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.num_points, 0);
  EXPECT_NE(r.reason.find("points"), std::string::npos) << r.reason;
  // Three confident pixels: below OpenCV's minimum.
  std::vector<float> three(npix, 1.0f);
  three[10] = three[500] = three[2000] = 9.0f;
  r = solve_pnp_pointmap(v.view(three), kFocal);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.num_points, 3);
  EXPECT_FALSE(r.reason.empty());
  // Non-finite points are dropped, not passed to OpenCV.
  std::vector<float> nan_xyz(npix * 3, NAN);
  PointmapView nan_view{kW, kH, nan_xyz, {}, {}};
  r = solve_pnp_pointmap(nan_view, kFocal);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.num_points, 0);
  // Bad focal and bad sizes.
  EXPECT_FALSE(solve_pnp_pointmap(v.view(), 0.0).ok);
  EXPECT_FALSE(solve_pnp_pointmap(v.view(), NAN).ok);
  PointmapView short_view{kW, kH, std::span<const float>(v.xyz_world).first(10), {}, {}};
  EXPECT_FALSE(solve_pnp_pointmap(short_view, kFocal).ok);
  // All points on one 3D point: no pose is determined, so none is claimed.
  std::vector<float> same(npix * 3, 1.0f);
  PointmapView same_view{kW, kH, same, {}, {}};
  r = solve_pnp_pointmap(same_view, kFocal);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.num_points, int(npix));
  EXPECT_NE(r.reason.find("no pose"), std::string::npos) << r.reason;
  EXPECT_EQ(r.cam_from_world.matrix(), Rigid3d{}.matrix());
  // In a batch, the failing image does not affect the others.
  std::vector<PointmapView> batch{v.view(), v.view(low), v.view()};
  const auto rs = solve_pnp_all(batch, kFocal);
  EXPECT_TRUE(rs[0].ok);
  EXPECT_FALSE(rs[1].ok);
  EXPECT_TRUE(rs[2].ok);
}

TEST(Pnp, ThreadCountDoesNotChangeResults) {
  const auto views = render_ring(5);
  std::vector<PointmapView> pm;
  for (const auto& v : views) pm.push_back(v.view());
  PnpOptions one, many;
  one.num_threads = 1;
  many.num_threads = 4;
  const auto a = solve_pnp_all(pm, kFocal, one), b = solve_pnp_all(pm, kFocal, many);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_TRUE(a[i].ok && b[i].ok);
    EXPECT_EQ(a[i].cam_from_world.matrix(), b[i].cam_from_world.matrix()) << i;
    EXPECT_EQ(a[i].num_inliers, b[i].num_inliers);
  }
}

TEST(Pnp, WrongFocalIsWorse) {
  // The pose error grows when PnP is given a wrong focal: the focal matters.
  const auto v = render_ring(1)[0];
  const Rigid3d gt = v.cam_from_world();
  const PnpResult good = solve_pnp_pointmap(v.view(), kFocal);
  const PnpResult bad = solve_pnp_pointmap(v.view(), kFocal * 1.3);
  ASSERT_TRUE(good.ok);
  const double e_good = (camera_center(good.cam_from_world) - camera_center(gt)).norm();
  const double e_bad = bad.ok ? (camera_center(bad.cam_from_world) - camera_center(gt)).norm() : 1e9;
  EXPECT_GT(e_bad, 100 * e_good + 1e-3);
}

// The official pipeline output on real images with the tiny random weights:
// its raw confidences stay below 6, so the official DirectRegister gets an
// exception in every solvePnPRansac and silently stores the identity. We must
// report each failure instead; with a lower threshold PnP runs on the same
// data without crashing and reports a consistent result.
TEST(PnpGolden, PipelineTinyOutputs) {
  R3_REQUIRE_GOLDEN(path, "pipeline_tiny/expected.safetensors");
  const SafetensorsFile file = SafetensorsFile::open(path);
  const HostTensor& pts = file.at("224/MST/k0/pts3d");
  const HostTensor& conf = file.at("224/MST/k0/conf");
  ASSERT_EQ(pts.shape.size(), 4u);
  const int n = int(pts.shape[0]), H = int(pts.shape[1]), W = int(pts.shape[2]);
  const auto xyz = pts.view<float>();
  const auto c = conf.view<float>();
  const size_t npix = size_t(H) * W;
  std::vector<PointmapView> views;
  for (int i = 0; i < n; ++i)
    views.push_back({W, H, xyz.subspan(size_t(i) * npix * 3, npix * 3), c.subspan(size_t(i) * npix, npix), {}});
  const double focal = 0.5 * W / std::tan(30.0 * 3.14159265358979323846 / 180);  // any positive focal
  const auto strict = solve_pnp_all(views, focal);
  for (int i = 0; i < n; ++i) {
    size_t confident = 0;
    for (size_t p = 0; p < npix; ++p) confident += c[size_t(i) * npix + p] > 6.0f;
    EXPECT_EQ(confident, 0u) << "image " << i << ": the official confidences of this case stay below 6";
    EXPECT_EQ(strict[size_t(i)].num_points, 0);
    EXPECT_FALSE(strict[size_t(i)].ok);
    EXPECT_NE(strict[size_t(i)].reason.find("only 0 points with conf > 6"), std::string::npos) << strict[size_t(i)].reason;
  }
  // Every pixel: a solved image's pose explains its inliers (reprojected here
  // within the 5 px RANSAC threshold); a failed one says why on one line.
  PnpOptions loose;
  loose.min_conf = 0.0;
  const auto all = solve_pnp_all(views, focal, loose);
  int solved = 0;
  for (int i = 0; i < n; ++i) {
    const PnpResult& r = all[size_t(i)];
    EXPECT_EQ(r.num_points, int(npix));
    EXPECT_LE(r.num_inliers, r.num_points);
    if (!r.ok) {
      EXPECT_FALSE(r.reason.empty()) << "image " << i;
      EXPECT_EQ(r.reason.find('\n'), std::string::npos) << r.reason;
      EXPECT_EQ(r.num_inliers, 0) << "image " << i;
      continue;
    }
    ++solved;
    EXPECT_TRUE(r.reason.empty()) << r.reason;
    EXPECT_LT((r.world_from_cam.matrix() * r.cam_from_world.matrix() - Eigen::Matrix4d::Identity()).norm(), 1e-9);
    const float f = float(focal);  // PnP takes K in float32
    int within = 0;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const float* q = &xyz[(size_t(i) * npix + size_t(y) * W + x) * 3];
        const Eigen::Vector3d pc = r.cam_from_world * Eigen::Vector3d(q[0], q[1], q[2]);
        if (pc.z() <= 0) continue;
        const double u = f * pc.x() / pc.z() + W / 2.0, v = f * pc.y() / pc.z() + H / 2.0;
        within += std::hypot(u - x, v - y) <= 5.0;
      }
    EXPECT_GE(r.num_inliers, 4) << "image " << i;
    EXPECT_GE(within, r.num_inliers * 9 / 10) << "image " << i << ": the pose reprojects " << within << " points within 5 px, "
                                              << r.num_inliers << " inliers claimed";
  }
  EXPECT_GT(solved, 0) << "no image solved: the pose check above never ran";
}

}  // namespace
}  // namespace r3
