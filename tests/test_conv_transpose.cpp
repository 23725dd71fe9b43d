// Transposed convolution (kernel = stride, no padding) against a naive
// double-precision reference.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "runtime/ops/conv_transpose.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::compare;

namespace {

struct ConvTCase {
  int64_t B, Cin, H, W, Cout;
  int s;
  bool bias;
  bool f16 = false;  // weight and bias stored as float16
};

void PrintTo(const ConvTCase& c, std::ostream* os) {
  *os << "B" << c.B << " Cin" << c.Cin << " " << c.H << "x" << c.W << " Cout" << c.Cout << " s" << c.s
      << (c.bias ? " bias" : "") << (c.f16 ? " f16" : "");
}

class ConvTransposeTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<ConvTCase> {};

TEST_P(ConvTransposeTest, MatchesReference) {
  const ConvTCase c = GetParam();
  const int64_t Ho = c.H * c.s, Wo = c.W * c.s;
  auto x = r3::test::random_floats(size_t(c.B * c.Cin * c.H * c.W), 31);
  auto w = r3::test::random_floats(size_t(c.Cin * c.Cout * c.s * c.s), 32, -0.3f, 0.3f);
  auto b = r3::test::random_floats(size_t(c.Cout), 33);
  auto dx = r3::test::upload({c.B, c.Cin, c.H, c.W}, x);
  auto dw = c.f16 ? r3::test::upload_f16({c.Cin, c.Cout, c.s, c.s}, w) : r3::test::upload({c.Cin, c.Cout, c.s, c.s}, w);
  auto db = c.f16 ? r3::test::upload_f16({c.Cout}, b) : r3::test::upload({c.Cout}, b);
  auto dy = r3::test::poisoned({c.B, c.Cout, Ho, Wo});
  CommandStream cs(ctx());
  ops::record_conv_transpose(cs, dx, dw, c.bias ? &db : nullptr, dy, c.s);
  cs.submit_and_wait();

  std::vector<float> ref(size_t(c.B * c.Cout * Ho * Wo));
  for (int64_t n = 0; n < c.B; ++n)
    for (int64_t o = 0; o < c.Cout; ++o)
      for (int64_t oy = 0; oy < Ho; ++oy)
        for (int64_t ox = 0; ox < Wo; ++ox) {
          const int64_t y = oy / c.s, i = oy % c.s, xx = ox / c.s, j = ox % c.s;
          double acc = c.bias ? b[size_t(o)] : 0.0;
          for (int64_t ci = 0; ci < c.Cin; ++ci)
            acc += double(x[size_t(((n * c.Cin + ci) * c.H + y) * c.W + xx)]) *
                   w[size_t(((ci * c.Cout + o) * c.s + i) * c.s + j)];
          ref[size_t(((n * c.Cout + o) * Ho + oy) * Wo + ox)] = float(acc);
        }
  auto cmp = compare(dy.download(), ref);
  EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
}

INSTANTIATE_TEST_SUITE_P(Shapes, ConvTransposeTest,
                         ::testing::Values(ConvTCase{1, 1, 1, 1, 1, 1, false}, ConvTCase{2, 3, 5, 3, 17, 2, true},
                                           ConvTCase{1, 17, 3, 5, 3, 4, true}, ConvTCase{2, 17, 17, 1, 8, 2, false},
                                           ConvTCase{1, 20, 6, 7, 33, 4, true},
                                           ConvTCase{1, 5, 3, 4, 9, 2, true, true}));

TEST_F(ConvTransposeTest, RejectsBadShapes) {
  auto dx = r3::test::upload({1, 3, 2, 2}, std::vector<float>(12, 1.f));
  auto dw = r3::test::upload({3, 5, 2, 2}, std::vector<float>(60, 1.f));
  auto dw_conv_layout = r3::test::upload({5, 3, 2, 2}, std::vector<float>(60, 1.f));
  auto dy = r3::test::poisoned({1, 5, 4, 4});
  CommandStream cs(ctx());
  EXPECT_THROW(ops::record_conv_transpose(cs, dx, dw_conv_layout, nullptr, dy, 2), Error);
  EXPECT_THROW(ops::record_conv_transpose(cs, dx, dw, nullptr, dy, 4), Error);  // kernel != stride
  EXPECT_THROW(ops::record_conv_transpose(cs, dx, dw, &dx, dy, 2), Error);      // bias size
  EXPECT_EQ(cs.pending(), 0u);
}

}  // namespace
