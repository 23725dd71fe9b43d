// Patch embedding (Conv 16x16 stride 16 written as tokens) against a naive
// double-precision reference.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "runtime/ops/patch_embed.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::compare;

namespace {

struct PatchCase {
  int64_t B, Cin, H, W, C;
  int patch;
  bool f16 = false;  // weight and bias stored as float16
};

void PrintTo(const PatchCase& c, std::ostream* os) {
  *os << "B" << c.B << " Cin" << c.Cin << " " << c.H << "x" << c.W << " C" << c.C << " patch" << c.patch << (c.f16 ? " f16" : "");
}

class PatchEmbedTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<PatchCase> {};

TEST_P(PatchEmbedTest, MatchesReference) {
  const PatchCase c = GetParam();
  const int64_t P = c.patch, h = c.H / P, w = c.W / P, N = h * w;
  auto x = r3::test::random_floats(size_t(c.B * c.Cin * c.H * c.W), 41);
  auto wt = r3::test::random_floats(size_t(c.C * c.Cin * P * P), 42, -0.1f, 0.1f);
  auto b = r3::test::random_floats(size_t(c.C), 43);
  auto dx = r3::test::upload({c.B, c.Cin, c.H, c.W}, x);
  auto dw = c.f16 ? r3::test::upload_f16({c.C, c.Cin, P, P}, wt) : r3::test::upload({c.C, c.Cin, P, P}, wt);
  auto db = c.f16 ? r3::test::upload_f16({c.C}, b) : r3::test::upload({c.C}, b);
  auto dy = r3::test::poisoned({c.B, N, c.C});
  CommandStream cs(ctx());
  ops::record_patch_embed(cs, dx, dw, db, dy, c.patch);
  cs.submit_and_wait();

  std::vector<float> ref(size_t(c.B * N * c.C));
  for (int64_t n = 0; n < c.B; ++n)
    for (int64_t t = 0; t < N; ++t)
      for (int64_t o = 0; o < c.C; ++o) {
        const int64_t ty = t / w, tx = t % w;
        double acc = b[size_t(o)];
        for (int64_t ci = 0; ci < c.Cin; ++ci)
          for (int64_t ky = 0; ky < P; ++ky)
            for (int64_t kx = 0; kx < P; ++kx)
              acc += double(x[size_t(((n * c.Cin + ci) * c.H + ty * P + ky) * c.W + tx * P + kx)]) *
                     wt[size_t(((o * c.Cin + ci) * P + ky) * P + kx)];
        ref[size_t((n * N + t) * c.C + o)] = float(acc);
      }
  auto cmp = compare(dy.download(), ref);
  EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
}

INSTANTIATE_TEST_SUITE_P(Shapes, PatchEmbedTest,
                         ::testing::Values(PatchCase{1, 3, 16, 16, 1, 16}, PatchCase{2, 7, 32, 48, 17, 16},
                                           PatchCase{1, 3, 48, 16, 20, 16}, PatchCase{1, 3, 80, 64, 33, 16},
                                           PatchCase{2, 3, 9, 6, 5, 3},  // scalar path (patch % 4 != 0)
                                           PatchCase{1, 1, 4, 12, 3, 4},
                                           PatchCase{1, 7, 32, 16, 17, 16, true},  // float16 weights, RGBA16F texels
                                           PatchCase{1, 3, 6, 9, 5, 3, true}));

TEST_F(PatchEmbedTest, RejectsBadShapes) {
  auto dx = r3::test::upload({1, 3, 24, 16}, std::vector<float>(3 * 24 * 16, 1.f));  // 24 is not a multiple of 16
  auto dw = r3::test::upload({4, 3, 16, 16}, std::vector<float>(4 * 3 * 256, 1.f));
  auto db = r3::test::upload({4}, std::vector<float>(4, 1.f));
  auto dy = r3::test::poisoned({1, 1, 4});
  CommandStream cs(ctx());
  EXPECT_THROW(ops::record_patch_embed(cs, dx, dw, db, dy), Error);
  auto dx16 = r3::test::upload({1, 3, 16, 16}, std::vector<float>(3 * 256, 1.f));
  auto dy_bad = r3::test::poisoned({1, 2, 4});
  EXPECT_THROW(ops::record_patch_embed(cs, dx16, dw, db, dy_bad), Error);
  EXPECT_EQ(cs.pending(), 0u);
}

}  // namespace
