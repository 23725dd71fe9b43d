// LayerNorm kernel against a naive double-precision reference.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "runtime/ops/layer_norm.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::compare;

namespace {

std::vector<float> layer_norm_ref(const std::vector<float>& x, const std::vector<float>& g,
                                  const std::vector<float>& b, int64_t M, int64_t C, double eps) {
  std::vector<float> y(size_t(M * C));
  for (int64_t m = 0; m < M; ++m) {
    const float* r = &x[size_t(m * C)];
    double mean = 0, var = 0;
    for (int64_t c = 0; c < C; ++c) mean += r[c];
    mean /= double(C);
    for (int64_t c = 0; c < C; ++c) var += (r[c] - mean) * (r[c] - mean);
    var /= double(C);
    const double rstd = 1.0 / std::sqrt(var + eps);
    for (int64_t c = 0; c < C; ++c) y[size_t(m * C + c)] = float((r[c] - mean) * rstd * g[size_t(c)] + b[size_t(c)]);
  }
  return y;
}

struct LayerNormCase {
  int64_t M, C;
  float offset;  // added to every input: a large common mean tests the variance's stability
  float eps;
};

class LayerNormTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<LayerNormCase> {};

void check_case(Context& ctx, const LayerNormCase& c, ops::LayerNormVariant variant) {
  auto x = r3::test::random_floats(size_t(c.M * c.C), 11, -2.f, 2.f);
  for (auto& v : x) v += c.offset;
  auto g = r3::test::random_floats(size_t(c.C), 12, 0.5f, 1.5f);
  auto b = r3::test::random_floats(size_t(c.C), 13);
  auto dx = r3::test::upload({c.M, c.C}, x), dg = r3::test::upload({c.C}, g), db = r3::test::upload({c.C}, b);
  auto dy = r3::test::poisoned({c.M, c.C});
  CommandStream cs(ctx);
  ops::record_layer_norm(cs, dx, dg, db, dy, c.eps, variant);
  cs.submit_and_wait();
  auto cmp = compare(dy.download(), layer_norm_ref(x, g, b, c.M, c.C, c.eps));
  EXPECT_TRUE(cmp.within(1e-5)) << ops::layer_norm_variant_name(variant) << ": " << cmp.str();
}

TEST_P(LayerNormTest, MatchesReference) { check_case(ctx(), GetParam(), ops::LayerNormVariant::Auto); }

TEST_P(LayerNormTest, PerRowVariantMatchesReference) { check_case(ctx(), GetParam(), ops::LayerNormVariant::PerRow); }

TEST_P(LayerNormTest, SubgroupVariantMatchesReference) {
  const auto v = ops::LayerNormVariant::Subgroup;
  if (auto why = ops::layer_norm_variant_unavailable(ctx().info(), v); !why.empty())
    GTEST_SKIP() << "subgroup LayerNorm not run: " << why;
  check_case(ctx(), GetParam(), v);
}

TEST(LayerNormVariant, AutoPicksByDevice) {
  DeviceInfo cpu, gpu;
  cpu.type = VK_PHYSICAL_DEVICE_TYPE_CPU;
  gpu.type = VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU;
  for (DeviceInfo* d : {&cpu, &gpu}) {
    d->subgroup_arithmetic = true;
    d->subgroup_size = 32;
    d->max_workgroup_invocations = 1024;
  }
  EXPECT_EQ(ops::resolve_layer_norm_variant(cpu, ops::LayerNormVariant::Auto), ops::LayerNormVariant::PerRow);
  EXPECT_EQ(ops::resolve_layer_norm_variant(gpu, ops::LayerNormVariant::Auto), ops::LayerNormVariant::Subgroup);
  EXPECT_EQ(ops::resolve_layer_norm_variant(cpu, ops::LayerNormVariant::Subgroup), ops::LayerNormVariant::Subgroup);
  gpu.subgroup_arithmetic = false;
  EXPECT_EQ(ops::resolve_layer_norm_variant(gpu, ops::LayerNormVariant::Auto), ops::LayerNormVariant::PerRow);
  EXPECT_FALSE(ops::layer_norm_variant_unavailable(gpu, ops::LayerNormVariant::Subgroup).empty());
}

INSTANTIATE_TEST_SUITE_P(Shapes, LayerNormTest,
                         ::testing::Values(LayerNormCase{1, 1, 0.f, 1e-6f}, LayerNormCase{1, 4, 0.f, 1e-6f},
                                           LayerNormCase{3, 17, 0.f, 1e-6f}, LayerNormCase{17, 3, 0.f, 1e-5f},
                                           LayerNormCase{61, 127, 0.f, 1e-6f}, LayerNormCase{127, 64, 0.f, 1e-6f},
                                           LayerNormCase{20, 768, 0.f, 1e-6f}, LayerNormCase{63, 1024, 0.f, 1e-6f},
                                           LayerNormCase{5, 1024, 300.f, 1e-6f}, LayerNormCase{7, 61, -50.f, 1e-6f}));

TEST_F(LayerNormTest, ConstantRowGivesBeta) {
  // var = 0: the output is beta exactly up to eps (x - mean = 0 whatever eps).
  const int64_t M = 3, C = 8;
  std::vector<float> x(size_t(M * C), 2.5f);
  auto g = r3::test::random_floats(size_t(C), 5), b = r3::test::random_floats(size_t(C), 6);
  auto dx = r3::test::upload({M, C}, x), dg = r3::test::upload({C}, g), db = r3::test::upload({C}, b);
  auto dy = r3::test::poisoned({M, C});
  CommandStream cs(ctx());
  ops::record_layer_norm(cs, dx, dg, db, dy, 1e-6f);
  cs.submit_and_wait();
  auto y = dy.download();
  for (int64_t i = 0; i < M * C; ++i) EXPECT_EQ(y[size_t(i)], b[size_t(i % C)]) << "element " << i;
}

// Each variant forced (issue #6; lavapipe runs both). One the device cannot
// run is reported as skipped with the reason, never counted as passed.
class LayerNormVariantTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<ops::LayerNormVariant> {
 protected:
  void SetUp() override {
    VulkanTest::SetUp();
    if (auto why = ops::layer_norm_variant_unavailable(ctx().info(), GetParam()); !why.empty())
      GTEST_SKIP() << ops::layer_norm_variant_name(GetParam()) << " LayerNorm not run: " << why;
  }
};

TEST_P(LayerNormVariantTest, ViewsAtAnOffset) {
  // Input, gamma and output are views 4 floats (16 bytes, the device binding
  // alignment) into larger buffers; C = 17 takes the scalar path, C = 32 the vector path.
  const auto v = GetParam();
  for (int64_t C : {17, 32}) {
    const int64_t M = 9;
    auto xs = r3::test::random_floats(size_t(M * C + 4), 21);
    auto gs = r3::test::random_floats(size_t(C + 4), 22);
    auto b = r3::test::random_floats(size_t(C), 23);
    auto dxs = r3::test::upload({M * C + 4}, xs), dgs = r3::test::upload({C + 4}, gs), db = r3::test::upload({C}, b);
    auto dys = r3::test::poisoned({M * C + 8});
    auto dx = dxs.view(4, {M, C}), dg = dgs.view(4, {C}), dy = dys.view(4, {M, C});
    CommandStream cs(ctx());
    ops::record_layer_norm(cs, dx, dg, db, dy, 1e-6f, v);
    cs.submit_and_wait();
    std::vector<float> x(xs.begin() + 4, xs.end()), g(gs.begin() + 4, gs.end());
    auto all = dys.download();
    auto cmp = compare(std::vector<float>(all.begin() + 4, all.begin() + 4 + M * C), layer_norm_ref(x, g, b, M, C, 1e-6));
    EXPECT_TRUE(cmp.within(1e-5)) << ops::layer_norm_variant_name(v) << " C=" << C << ": " << cmp.str();
    for (int i : {0, 1, 2, 3}) EXPECT_TRUE(std::isnan(all[size_t(i)])) << "wrote before the output view";
    for (int64_t i = 4 + M * C; i < M * C + 8; ++i) EXPECT_TRUE(std::isnan(all[size_t(i)])) << "wrote past the output view";
  }
}

TEST_P(LayerNormVariantTest, InPlace) {
  // Each element is read and then written by one invocation only: y == x is allowed.
  const auto v = GetParam();
  for (int64_t C : {17, 64}) {
    const int64_t M = 13;
    auto x = r3::test::random_floats(size_t(M * C), 24);
    auto g = r3::test::random_floats(size_t(C), 25), b = r3::test::random_floats(size_t(C), 26);
    auto dx = r3::test::upload({M, C}, x), dg = r3::test::upload({C}, g), db = r3::test::upload({C}, b);
    CommandStream cs(ctx());
    ops::record_layer_norm(cs, dx, dg, db, dx, 1e-6f, v);
    cs.submit_and_wait();
    auto cmp = compare(dx.download(), layer_norm_ref(x, g, b, M, C, 1e-6));
    EXPECT_TRUE(cmp.within(1e-5)) << ops::layer_norm_variant_name(v) << " C=" << C << ": " << cmp.str();
  }
}

INSTANTIATE_TEST_SUITE_P(Variants, LayerNormVariantTest,
                         ::testing::Values(ops::LayerNormVariant::PerRow, ops::LayerNormVariant::Subgroup),
                         [](const auto& info) {
                           return info.param == ops::LayerNormVariant::PerRow ? "PerRow" : "Subgroup";
                         });

TEST_F(LayerNormTest, RejectsMismatchedShapes) {
  auto dx = r3::test::upload({4, 8}, std::vector<float>(32, 1.f));
  auto dg = r3::test::upload({7}, std::vector<float>(7, 1.f)), db = r3::test::upload({8}, std::vector<float>(8, 0.f));
  auto dg8 = r3::test::upload({8}, std::vector<float>(8, 1.f));
  auto dy = r3::test::poisoned({4, 8}), dy_bad = r3::test::poisoned({4, 7});
  CommandStream cs(ctx());
  EXPECT_THROW(ops::record_layer_norm(cs, dx, dg, db, dy, 1e-6f), Error);
  EXPECT_THROW(ops::record_layer_norm(cs, dx, dg8, db, dy_bad, 1e-6f), Error);
}

}  // namespace
