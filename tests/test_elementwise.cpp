// Elementwise kernels against host references.
#include <gtest/gtest.h>

#include "runtime/ops/elementwise.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;

namespace {

class ElementwiseTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<int64_t> {};

TEST_P(ElementwiseTest, AddMatchesHost) {
  const int64_t n = GetParam();
  auto a = r3::test::random_floats(size_t(n), 31), b = r3::test::random_floats(size_t(n), 32);
  auto da = r3::test::upload({n}, a), db = r3::test::upload({n}, b);
  auto dy = r3::test::poisoned({n});
  CommandStream cs(ctx());
  ops::record_add(cs, da, db, dy);
  cs.submit_and_wait();
  auto y = dy.download();
  // fp32 a + b is exact-rounded on both sides: bit-identical.
  for (int64_t i = 0; i < n; ++i) ASSERT_EQ(y[size_t(i)], a[size_t(i)] + b[size_t(i)]) << "element " << i;
}

INSTANTIATE_TEST_SUITE_P(Sizes, ElementwiseTest, ::testing::Values(1, 3, 4, 17, 61, 64, 127, 1000, 768 * 1024 + 12));

TEST_F(ElementwiseTest, AddInPlaceOnViews) {
  // In place on a view 4 floats into its buffer; 203 values take the scalar
  // path, 204 the vector path. Values outside the view stay as they were.
  for (int64_t n : {203, 204}) {
    auto a = r3::test::random_floats(size_t(n + 8), 41), b = r3::test::random_floats(size_t(n), 42);
    auto da_all = r3::test::upload({n + 8}, a), db = r3::test::upload({n}, b);
    auto da = da_all.view(4, {n});
    CommandStream cs(ctx());
    ops::record_add(cs, da, db, da);
    cs.submit_and_wait();
    auto y = da_all.download();
    for (int64_t i = 0; i < n + 8; ++i) {
      const bool inside = i >= 4 && i < n + 4;
      ASSERT_EQ(y[size_t(i)], inside ? a[size_t(i)] + b[size_t(i - 4)] : a[size_t(i)]) << "n=" << n << " element " << i;
    }
  }
}

TEST_F(ElementwiseTest, AddRejectsBadShapes) {
  auto da = r3::test::upload({8}, std::vector<float>(8, 1.f)), db = r3::test::upload({7}, std::vector<float>(7, 1.f));
  auto dy = r3::test::poisoned({8});
  CommandStream cs(ctx());
  EXPECT_THROW(ops::record_add(cs, da, db, dy), Error);
  auto big = r3::test::upload({16}, std::vector<float>(16, 1.f));
  // Output overlapping its input by a shifted range.
  EXPECT_THROW(ops::record_add(cs, big.view(0, {8}), da, big.view(4, {8})), Error);
}

}  // namespace
