// Head postprocess (depth 'exp', conf 'exp' vmin 1) against double-precision
// expm1/exp, including the small norms where exp(d)-1 would cancel.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "runtime/ops/postprocess.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::compare;

namespace {

class PostprocessTest : public r3::test::VulkanTest {};

struct Reference {
  std::vector<float> pts, conf;
};

Reference postprocess_ref(const std::vector<float>& out, int64_t B, int64_t HW) {
  Reference r;
  for (int64_t b = 0; b < B; ++b)
    for (int64_t q = 0; q < HW; ++q) {
      double v[3];
      for (int k = 0; k < 3; ++k) v[k] = out[size_t((b * 4 + k) * HW + q)];
      const double d = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
      for (int k = 0; k < 3; ++k) r.pts.push_back(float(v[k] / std::max(d, 1e-8) * std::expm1(d)));
      r.conf.push_back(float(1.0 + std::exp(double(out[size_t((b * 4 + 3) * HW + q)]))));
    }
  return r;
}

// Worst per-element relative error (elements with |ref| below `floor` count absolutely against it).
double max_rel(const std::vector<float>& out, const std::vector<float>& ref, double floor) {
  double worst = 0;
  for (size_t i = 0; i < ref.size(); ++i) {
    const double e = std::abs(double(out[i]) - ref[i]) / std::max(std::abs(double(ref[i])), floor);
    worst = std::isnan(e) ? INFINITY : std::max(worst, e);
  }
  return worst;
}

TEST_F(PostprocessTest, MatchesExpm1AndExp) {
  // Per pixel a direction scaled to a norm spanning 1e-12 .. 60 (log-spaced),
  // and a confidence logit spanning -30 .. 30.
  const int64_t B = 2, H = 7, W = 37, HW = H * W, P = B * HW;
  auto dirs = r3::test::random_floats(size_t(P * 3), 61);
  std::vector<float> out(size_t(B * 4 * HW));
  for (int64_t i = 0; i < P; ++i) {
    const int64_t b = i / HW, q = i % HW;
    const double t = double(i) / double(P - 1);
    const double norm = std::pow(10.0, -12.0 + t * (12.0 + std::log10(60.0)));
    double v[3] = {dirs[size_t(3 * i)], dirs[size_t(3 * i + 1)], dirs[size_t(3 * i + 2)] + 1e-3};
    const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (int k = 0; k < 3; ++k) out[size_t((b * 4 + k) * HW + q)] = float(v[k] / n * norm);
    out[size_t((b * 4 + 3) * HW + q)] = float(-30.0 + 60.0 * t);
  }
  auto dx = r3::test::upload({B, 4, H, W}, out);
  auto dp = r3::test::poisoned({B, H, W, 3}), dc = r3::test::poisoned({B, H, W});
  CommandStream cs(ctx());
  ops::record_postprocess(cs, dx, dp, dc);
  cs.submit_and_wait();
  const Reference ref = postprocess_ref(out, B, HW);
  const auto pts = dp.download(), conf = dc.download();
  auto cp = compare(pts, ref.pts), cc = compare(conf, ref.conf);
  EXPECT_TRUE(cp.within(1e-5)) << cp.str();
  EXPECT_TRUE(cc.within(1e-6)) << cc.str();
  // Elementwise, a few float ulps: the norm d itself is rounded to float, and
  // expm1 turns its relative error e into ~d*e (PyTorch has the same), so the
  // point error is measured relative to |p| * (1 + d).
  double worst_pts = 0;
  for (int64_t i = 0; i < P; ++i) {
    const float* r = &ref.pts[size_t(3 * i)];
    const double norm = std::sqrt(double(r[0]) * r[0] + double(r[1]) * r[1] + double(r[2]) * r[2]);
    const double d = std::log1p(norm);  // |p| = expm1(d)
    for (int k = 0; k < 3; ++k) {
      const double e = std::abs(double(pts[size_t(3 * i + k)]) - r[k]) / (norm * (1 + d));
      worst_pts = std::isnan(e) ? INFINITY : std::max(worst_pts, e);
    }
  }
  EXPECT_LT(worst_pts, 5e-7);
  EXPECT_LT(max_rel(conf, ref.conf, 1e-30), 5e-7);
}

TEST_F(PostprocessTest, ZeroVectorGivesZeroPoint) {
  std::vector<float> out = {0, 0, 0, 0};
  auto dx = r3::test::upload({1, 4, 1, 1}, out);
  auto dp = r3::test::poisoned({1, 1, 1, 3}), dc = r3::test::poisoned({1, 1, 1});
  CommandStream cs(ctx());
  ops::record_postprocess(cs, dx, dp, dc);
  cs.submit_and_wait();
  EXPECT_EQ(dp.download(), std::vector<float>(3, 0.f));
  EXPECT_EQ(dc.download(), std::vector<float>{2.f});
}

TEST_F(PostprocessTest, RejectsBadShapes) {
  auto dx = r3::test::upload({1, 3, 2, 2}, std::vector<float>(12, 0.f));
  auto dp = r3::test::poisoned({1, 2, 2, 3}), dc = r3::test::poisoned({1, 2, 2});
  CommandStream cs(ctx());
  EXPECT_THROW(ops::record_postprocess(cs, dx, dp, dc), Error);
  EXPECT_EQ(cs.pending(), 0u);
}

}  // namespace
