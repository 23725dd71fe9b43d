// Weiszfeld focal estimate: golden/focal (the official
// estimate_focal_knowing_depth, pp = (W/2, H/2)) within 1e-4 relative.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"
#include "model/checkpoint/safetensors.h"
#include "pipeline/geometry/focal.h"
#include "tests/support/golden.h"

using namespace r3;

namespace {

// A pinhole pointmap with focal f and principal point (W/2, H/2) at random depths.
std::vector<float> pinhole_points(int H, int W, double f, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> depth(1.0, 5.0);
  std::vector<float> pts(size_t(H) * W * 3);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const double z = depth(rng);
      float* p = &pts[(size_t(y) * W + x) * 3];
      p[0] = float((x - W / 2.0) / f * z);
      p[1] = float((y - H / 2.0) / f * z);
      p[2] = float(z);
    }
  return pts;
}

}  // namespace

TEST(Focal, GoldenCases) {
  R3_REQUIRE_GOLDEN(path, "focal/expected.safetensors");
  const auto gold = SafetensorsFile::open(path);
  int cases = 0;
  for (int i = 0; gold.has(std::to_string(i) + "/pts3d"); ++i, ++cases) {
    const HostTensor& pts = gold.at(std::to_string(i) + "/pts3d");
    const int H = int(pts.shape.at(0)), W = int(pts.shape.at(1));
    const double expected = gold.at(std::to_string(i) + "/focal").to_float().at(0);
    const double f = estimate_focal_weiszfeld(pts.view<float>().data(), H, W);
    std::printf("  case %d (%dx%d): focal %.6f, expected %.6f, rel %.2e\n", i, W, H, f, expected,
                std::fabs(f - expected) / std::fabs(expected));
    // Measured ~1e-7 (float32 reference vs double reductions). The README allows 1e-4, but
    // 2e-6 still catches a wrong iteration count (3 instead of 10 is ~1e-5 off).
    EXPECT_NEAR(f, expected, 2e-6 * std::fabs(expected)) << "case " << i;
  }
  EXPECT_GE(cases, 4);
}

TEST(Focal, RecoversPinholeFocalAndIsRobust) {
  const int H = 48, W = 64;
  auto pts = pinhole_points(H, W, 57.5, 3);
  EXPECT_NEAR(estimate_focal_weiszfeld(pts.data(), H, W), 57.5, 1e-3);
  // Weiszfeld is an L1 fit: 5% gross outliers barely move it.
  std::mt19937 rng(9);
  for (int k = 0; k < H * W / 20; ++k) {
    float* p = &pts[(rng() % (H * W)) * 3];
    p[0] *= 3.f;
    p[1] *= -2.f;
  }
  EXPECT_NEAR(estimate_focal_weiszfeld(pts.data(), H, W), 57.5, 0.5);
  // Z = 0 pixels (rays at infinity, 0/0) are ignored via nan_to_num, not propagated.
  auto holes = pinhole_points(H, W, 40.0, 4);
  for (int k = 0; k < 50; ++k) holes[(k * 37 % (H * W)) * 3 + 2] = 0.f;
  holes[0] = holes[1] = holes[2] = 0.f;
  const double f = estimate_focal_weiszfeld(holes.data(), H, W);
  EXPECT_TRUE(std::isfinite(f));
  EXPECT_NEAR(f, 40.0, 1.0);
  // Focal clipped at >= 0: a mirrored pointmap gives a negative fit.
  auto mirrored = pinhole_points(H, W, 40.0, 5);
  for (size_t i = 0; i < mirrored.size(); i += 3) mirrored[i] = -mirrored[i], mirrored[i + 1] = -mirrored[i + 1];
  EXPECT_EQ(estimate_focal_weiszfeld(mirrored.data(), H, W), 0.0);
  std::vector<float> zeros(size_t(H) * W * 3, 0.f);
  EXPECT_THROW(estimate_focal_weiszfeld(zeros.data(), H, W), Error);
  EXPECT_THROW(estimate_focal_weiszfeld(zeros.data(), 0, W), Error);
}
