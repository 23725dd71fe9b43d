// GEMM / Linear kernel against a naive double-precision reference.
#include <gtest/gtest.h>

#include <cmath>

#include "runtime/ops/linear.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::compare;

namespace {

// erfc form: 1 + erf(x) cancels to 0 in double for x < -6.
double gelu_ref(double x) { return 0.5 * x * std::erfc(-x / std::sqrt(2.0)); }

std::vector<float> linear_ref(const std::vector<float>& x, const std::vector<float>& w, const std::vector<float>* b,
                              bool gelu, const std::vector<float>* r, int64_t M, int64_t N, int64_t K) {
  std::vector<float> y(static_cast<size_t>(M * N));
  for (int64_t m = 0; m < M; ++m)
    for (int64_t n = 0; n < N; ++n) {
      double acc = b ? (*b)[size_t(n)] : 0.0;
      for (int64_t k = 0; k < K; ++k) acc += double(x[size_t(m * K + k)]) * w[size_t(n * K + k)];
      if (gelu) acc = gelu_ref(acc);
      if (r) acc += (*r)[size_t(m * N + n)];
      y[size_t(m * N + n)] = float(acc);
    }
  return y;
}

struct LinearCase {
  int64_t M, N, K;
  bool bias, gelu, residual;
};

class LinearTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<LinearCase> {};

TEST_P(LinearTest, MatchesReference) {
  auto c = GetParam();
  auto x = r3::test::random_floats(size_t(c.M * c.K), 1);
  auto w = r3::test::random_floats(size_t(c.N * c.K), 2, -0.1f, 0.1f);
  auto b = r3::test::random_floats(size_t(c.N), 3);
  auto r = r3::test::random_floats(size_t(c.M * c.N), 4);
  auto dx = r3::test::upload({c.M, c.K}, x), dw = r3::test::upload({c.N, c.K}, w);
  auto db = r3::test::upload({c.N}, b), dr = r3::test::upload({c.M, c.N}, r);
  auto dy = r3::test::poisoned({c.M, c.N});
  CommandStream cs(ctx());
  ops::LinearOptions opt;
  opt.bias = c.bias ? &db : nullptr;
  opt.activation = c.gelu ? ops::Activation::Gelu : ops::Activation::None;
  opt.residual = c.residual ? &dr : nullptr;
  ops::record_linear(cs, ctx(), dx, dw, dy, opt);
  cs.submit_and_wait();
  auto ref = linear_ref(x, w, c.bias ? &b : nullptr, c.gelu, c.residual ? &r : nullptr, c.M, c.N, c.K);
  auto cmp = compare(dy.download(), ref);
  EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
}

INSTANTIATE_TEST_SUITE_P(
    Shapes, LinearTest,
    ::testing::Values(LinearCase{1, 1, 1, true, false, false}, LinearCase{3, 17, 61, true, false, false},
                      LinearCase{17, 3, 127, false, false, false}, LinearCase{61, 127, 3, true, true, false},
                      LinearCase{127, 61, 17, true, false, true}, LinearCase{20, 769, 64, true, true, true},
                      LinearCase{63, 96, 768, true, false, false}, LinearCase{768, 64, 96, true, true, false},
                      LinearCase{5, 7, 768, false, true, true}));

TEST_F(LinearTest, GeluMatchesErfOverWideRange) {
  // Identity weight: y = gelu(x) exactly exercises every branch of the erf approximation.
  const int64_t n = 4;
  std::vector<float> xs;
  for (float v = -12.f; v <= 12.f; v += 0.01f) xs.push_back(v);
  const int64_t M = int64_t(xs.size()) / n;
  xs.resize(size_t(M * n));
  std::vector<float> eye(size_t(n * n), 0.f);
  for (int64_t i = 0; i < n; ++i) eye[size_t(i * n + i)] = 1.f;
  auto dx = r3::test::upload({M, n}, xs), dw = r3::test::upload({n, n}, eye);
  auto dy = r3::test::poisoned({M, n});
  CommandStream cs(ctx());
  ops::LinearOptions opt;
  opt.activation = ops::Activation::Gelu;
  ops::record_linear(cs, ctx(), dx, dw, dy, opt);
  cs.submit_and_wait();
  auto y = dy.download();
  // Relative error down to |gelu| = 1e-12 (x ~ -7); below that the float32
  // exp(-x^2/2) itself carries ~1e-5 relative error and absolute error counts.
  double worst = 0, worst_x = 0;
  for (size_t i = 0; i < xs.size(); ++i) {
    double ref = gelu_ref(xs[i]);
    double err = std::abs(ref) > 1e-12 ? std::abs(y[i] - ref) / std::abs(ref) : std::abs(y[i] - ref) * 1e6;
    if (err > worst) { worst = err; worst_x = xs[i]; }
  }
  EXPECT_LT(worst, 1e-5) << "max relative GELU error at x=" << worst_x;
}

TEST_F(LinearTest, RejectsMismatchedShapes) {
  auto dx = r3::test::upload({4, 8}, std::vector<float>(32, 1.f));
  auto dw = r3::test::upload({3, 7}, std::vector<float>(21, 1.f));
  auto dy = r3::test::poisoned({4, 3});
  CommandStream cs(ctx());
  EXPECT_THROW(ops::record_linear(cs, ctx(), dx, dw, dy), Error);
}

}  // namespace
