// Conv2d (implicit GEMM over NCHW, with the ReLU-on-load and residual fusions)
// against a naive double-precision reference.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <functional>

#include "runtime/ops/batch_split.h"
#include "runtime/ops/conv2d.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::compare;

namespace {

struct ConvCase {
  int64_t B, Cin, H, W, Cout, kh, kw;
  int stride, pad;
  bool bias, relu_input, residual;
};

void PrintTo(const ConvCase& c, std::ostream* os) {
  *os << "B" << c.B << " Cin" << c.Cin << " " << c.H << "x" << c.W << " Cout" << c.Cout << " k" << c.kh << "x" << c.kw
      << " s" << c.stride << " p" << c.pad << (c.bias ? " bias" : "") << (c.relu_input ? " relu" : "")
      << (c.residual ? " residual" : "");
}

std::vector<float> conv2d_ref(const ConvCase& c, const std::vector<float>& x, const std::vector<float>& w,
                              const std::vector<float>& b, const std::vector<float>& r, int64_t Ho, int64_t Wo) {
  std::vector<float> y(size_t(c.B * c.Cout * Ho * Wo));
  for (int64_t n = 0; n < c.B; ++n)
    for (int64_t o = 0; o < c.Cout; ++o)
      for (int64_t oy = 0; oy < Ho; ++oy)
        for (int64_t ox = 0; ox < Wo; ++ox) {
          double acc = c.bias ? b[size_t(o)] : 0.0;
          for (int64_t ci = 0; ci < c.Cin; ++ci)
            for (int64_t ky = 0; ky < c.kh; ++ky)
              for (int64_t kx = 0; kx < c.kw; ++kx) {
                int64_t iy = oy * c.stride - c.pad + ky, ix = ox * c.stride - c.pad + kx;
                if (iy < 0 || iy >= c.H || ix < 0 || ix >= c.W) continue;
                double v = x[size_t(((n * c.Cin + ci) * c.H + iy) * c.W + ix)];
                if (c.relu_input) v = std::max(v, 0.0);
                acc += v * w[size_t(((o * c.Cin + ci) * c.kh + ky) * c.kw + kx)];
              }
          size_t i = size_t(((n * c.Cout + o) * Ho + oy) * Wo + ox);
          if (c.residual) acc += r[i];
          y[i] = float(acc);
        }
  return y;
}

// Runs case `c` (with register tile `config` forced, if any) against the reference.
void check_conv_case(Context& ctx, const ConvCase& c, const KernelConfig* config = nullptr) {
  const int64_t Ho = ops::conv2d_output_size(c.H, c.kh, c.stride, c.pad);
  const int64_t Wo = ops::conv2d_output_size(c.W, c.kw, c.stride, c.pad);
  auto x = r3::test::random_floats(size_t(c.B * c.Cin * c.H * c.W), 11);
  auto w = r3::test::random_floats(size_t(c.Cout * c.Cin * c.kh * c.kw), 12, -0.3f, 0.3f);
  auto b = r3::test::random_floats(size_t(c.Cout), 13);
  auto r = r3::test::random_floats(size_t(c.B * c.Cout * Ho * Wo), 14);
  auto dx = r3::test::upload({c.B, c.Cin, c.H, c.W}, x), dw = r3::test::upload({c.Cout, c.Cin, c.kh, c.kw}, w);
  auto db = r3::test::upload({c.Cout}, b), dr = r3::test::upload({c.B, c.Cout, Ho, Wo}, r);
  auto dy = r3::test::poisoned({c.B, c.Cout, Ho, Wo});
  CommandStream cs(ctx);
  ops::Conv2dParams prm;
  prm.stride = c.stride;
  prm.pad = c.pad;
  prm.relu_input = c.relu_input;
  prm.residual = c.residual ? &dr : nullptr;
  if (config) prm = ops::with_conv2d_config(prm, *config);
  ops::record_conv2d(cs, dx, dw, c.bias ? &db : nullptr, dy, prm);
  cs.submit_and_wait();
  auto cmp = compare(dy.download(), conv2d_ref(c, x, w, b, r, Ho, Wo));
  EXPECT_TRUE(cmp.within(1e-5)) << (config ? config->str() + ": " : std::string()) << cmp.str();
}

class Conv2dTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<ConvCase> {};

TEST_P(Conv2dTest, MatchesReference) { check_conv_case(ctx(), GetParam()); }

INSTANTIATE_TEST_SUITE_P(
    Shapes, Conv2dTest,
    ::testing::Values(
        //       B  Cin  H   W  Cout kh kw  s  p   bias   relu   res
        ConvCase{1, 1, 1, 1, 1, 1, 1, 1, 0, false, false, false},
        ConvCase{1, 1, 1, 1, 1, 3, 3, 1, 1, true, true, true},      // 1x1 image, all taps but the centre padded
        ConvCase{2, 3, 5, 5, 17, 3, 3, 1, 1, true, true, true},     // the RCU conv2 form
        ConvCase{1, 17, 17, 17, 3, 3, 3, 2, 1, true, false, false}, // stride-2 downsampling conv
        ConvCase{2, 17, 3, 5, 1, 1, 1, 1, 0, true, false, true},    // 1x1 conv (out_conv, head.4)
        ConvCase{1, 3, 17, 5, 17, 3, 3, 2, 0, false, true, false},
        ConvCase{1, 5, 1, 17, 8, 3, 3, 1, 1, false, false, true},
        ConvCase{1, 17, 6, 37, 20, 3, 3, 1, 1, true, true, false},  // several pixel tiles, partial last one
        ConvCase{2, 3, 5, 17, 5, 1, 1, 2, 0, true, false, false},   // 1x1 stride 2
        ConvCase{1, 3, 5, 17, 4, 2, 3, 1, 1, true, false, false},   // non-square kernel
        ConvCase{1, 61, 4, 20, 33, 3, 3, 1, 1, true, true, true},
        // W % 4 == 0: the input rows are read as RGBA texels.
        ConvCase{1, 3, 8, 12, 5, 3, 3, 1, 1, true, true, true},
        ConvCase{2, 5, 6, 8, 7, 3, 3, 2, 1, true, false, false},
        ConvCase{1, 17, 3, 64, 20, 1, 1, 1, 0, true, true, true},   // 1x1 with 32-pixel tiles
        ConvCase{1, 2, 6, 36, 17, 1, 1, 1, 0, false, false, false}, // ... and a partial last tile
        ConvCase{1, 3, 7, 8, 4, 5, 5, 1, 2, true, false, false},   // pad 2: segment starts mid-texel
        // Channel blocks of 4: exact (4, 8) and partial; 1x1 blocks of 8*32
        // interleaved pixels, several and a partial last one, with ReLU.
        ConvCase{1, 8, 5, 12, 7, 3, 3, 1, 1, true, true, false},
        ConvCase{2, 4, 3, 20, 5, 3, 3, 2, 1, false, false, true},
        ConvCase{1, 5, 2, 260, 17, 1, 1, 1, 0, true, true, true},
        ConvCase{1, 3, 3, 516, 6, 1, 1, 1, 0, false, false, false},
        // No padding: no masks (every input a kept output reads is inside).
        ConvCase{1, 7, 5, 20, 6, 3, 3, 1, 0, true, true, true},     // RGBA rows, scalar output
        ConvCase{2, 9, 6, 18, 10, 3, 3, 1, 0, true, false, true}));  // scalar rows, RGBA output

TEST_F(Conv2dTest, OtherRegisterTiles) {
  // The tile GPUs get (8 x 8) and one with a pixel count that is not a power of
  // two, on shapes with partial tiles in both directions.
  const ConvCase cases[] = {{1, 5, 6, 13, 14, 3, 3, 1, 1, true, true, true}, {2, 3, 9, 12, 6, 3, 3, 2, 1, true, false, true},
                            {1, 7, 3, 20, 9, 1, 1, 1, 0, true, false, true}};
  // 12 channels: the second block of Cout=14 passes the 16 packed ones (clamped loads).
  const std::pair<int, int> tiles[] = {{8, 8}, {4, 12}, {12, 8}};
  for (const auto& c : cases)
    for (const auto& [tco, tp] : tiles) {
      const int64_t Ho = ops::conv2d_output_size(c.H, c.kh, c.stride, c.pad), Wo = ops::conv2d_output_size(c.W, c.kw, c.stride, c.pad);
      auto x = r3::test::random_floats(size_t(c.B * c.Cin * c.H * c.W), 101);
      auto w = r3::test::random_floats(size_t(c.Cout * c.Cin * c.kh * c.kw), 102, -0.3f, 0.3f);
      auto b = r3::test::random_floats(size_t(c.Cout), 103), r = r3::test::random_floats(size_t(c.B * c.Cout * Ho * Wo), 104);
      auto dx = r3::test::upload({c.B, c.Cin, c.H, c.W}, x), dw = r3::test::upload({c.Cout, c.Cin, c.kh, c.kw}, w);
      auto db = r3::test::upload({c.Cout}, b), dr = r3::test::upload({c.B, c.Cout, Ho, Wo}, r);
      auto dy = r3::test::poisoned({c.B, c.Cout, Ho, Wo});
      ops::Conv2dParams prm{c.stride, c.pad, c.relu_input, c.residual ? &dr : nullptr};
      prm.tile_co = tco, prm.tile_px = tp;
      CommandStream cs(ctx());
      ops::record_conv2d(cs, dx, dw, &db, dy, prm);
      cs.submit_and_wait();
      auto cmp = compare(dy.download(), conv2d_ref(c, x, w, b, r, Ho, Wo));
      EXPECT_TRUE(cmp.within(1e-5)) << ::testing::PrintToString(c) << " tile " << tco << "x" << tp << ": " << cmp.str();
    }
}

TEST_F(Conv2dTest, ResidualConvUnitInTwoDispatches) {
  // RCU(x) = x + conv2(relu(conv1(relu(x)))), the DPT fusion blocks' unit.
  const int64_t B = 2, C = 9, H = 7, W = 12;
  auto x = r3::test::random_floats(size_t(B * C * H * W), 21);
  auto w1 = r3::test::random_floats(size_t(C * C * 9), 22, -0.3f, 0.3f), w2 = r3::test::random_floats(size_t(C * C * 9), 23, -0.3f, 0.3f);
  auto b1 = r3::test::random_floats(size_t(C), 24), b2 = r3::test::random_floats(size_t(C), 25);
  auto dx = r3::test::upload({B, C, H, W}, x);
  auto dw1 = r3::test::upload({C, C, 3, 3}, w1), dw2 = r3::test::upload({C, C, 3, 3}, w2);
  auto db1 = r3::test::upload({C}, b1), db2 = r3::test::upload({C}, b2);
  auto dt = r3::test::poisoned({B, C, H, W}), dy = r3::test::poisoned({B, C, H, W});
  // Weights packed once up front, as the model does at load.
  CommandStream pack(ctx());
  const auto pw1 = ops::record_pack_conv2d_weight(pack, dw1), pw2 = ops::record_pack_conv2d_weight(pack, dw2);
  pack.submit_and_wait();
  CommandStream cs(ctx());
  ops::record_conv2d(cs, dx, pw1, &db1, dt, {1, 1, true, nullptr});
  ops::record_conv2d(cs, dt, pw2, &db2, dy, {1, 1, true, &dx});
  cs.submit_and_wait();
  ConvCase c1{B, C, H, W, C, 3, 3, 1, 1, true, true, false};
  auto t = conv2d_ref(c1, x, w1, b1, {}, H, W);
  ConvCase c2 = c1;
  c2.residual = true;
  auto ref = conv2d_ref(c2, t, w2, b2, x, H, W);
  auto cmp = compare(dy.download(), ref);
  EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
}

TEST_F(Conv2dTest, FusionBlockInputInTwoDispatches) {
  // FeatureFusionBlock: s = a + RCU1(b) = a + (b + conv2(relu(conv1(relu(b))))),
  // with b as residual and a as residual2.
  const int64_t B = 1, C = 6, H = 5, W = 8;
  auto a = r3::test::random_floats(size_t(B * C * H * W), 81), bb = r3::test::random_floats(size_t(B * C * H * W), 82);
  auto w1 = r3::test::random_floats(size_t(C * C * 9), 83, -0.3f, 0.3f), w2 = r3::test::random_floats(size_t(C * C * 9), 84, -0.3f, 0.3f);
  auto b1 = r3::test::random_floats(size_t(C), 85), b2 = r3::test::random_floats(size_t(C), 86);
  auto da = r3::test::upload({B, C, H, W}, a), dbb = r3::test::upload({B, C, H, W}, bb);
  auto dw1 = r3::test::upload({C, C, 3, 3}, w1), dw2 = r3::test::upload({C, C, 3, 3}, w2);
  auto db1 = r3::test::upload({C}, b1), db2 = r3::test::upload({C}, b2);
  auto dt = r3::test::poisoned({B, C, H, W}), ds = r3::test::poisoned({B, C, H, W});
  CommandStream cs(ctx());
  ops::record_conv2d(cs, dbb, dw1, &db1, dt, {1, 1, true, nullptr});
  ops::Conv2dParams second{1, 1, true, &dbb};
  second.residual2 = &da;
  ops::record_conv2d(cs, dt, dw2, &db2, ds, second);
  cs.submit_and_wait();
  ConvCase c1{B, C, H, W, C, 3, 3, 1, 1, true, true, false};
  auto t = conv2d_ref(c1, bb, w1, b1, {}, H, W);
  ConvCase c2 = c1;
  c2.residual = true;
  auto rcu = conv2d_ref(c2, t, w2, b2, bb, H, W);
  for (size_t i = 0; i < rcu.size(); ++i) rcu[i] = a[i] + rcu[i];
  auto cmp = compare(ds.download(), rcu);
  EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
}

TEST_F(Conv2dTest, Float16WeightsAndBias) {
  const ConvCase c{2, 5, 6, 12, 17, 3, 3, 1, 1, true, false, false};
  auto x = r3::test::random_floats(size_t(c.B * c.Cin * c.H * c.W), 91);
  auto w = r3::test::random_floats(size_t(c.Cout * c.Cin * 9), 92, -0.3f, 0.3f);
  auto b = r3::test::random_floats(size_t(c.Cout), 93);
  auto dx = r3::test::upload({c.B, c.Cin, c.H, c.W}, x);
  auto dw = r3::test::upload_f16({c.Cout, c.Cin, 3, 3}, w), db = r3::test::upload_f16({c.Cout}, b);
  auto dy = r3::test::poisoned({c.B, c.Cout, c.H, c.W});
  CommandStream cs(ctx());
  ops::record_conv2d(cs, dx, dw, &db, dy, {1, 1, false, nullptr});
  cs.submit_and_wait();
  auto cmp = compare(dy.download(), conv2d_ref(c, x, w, b, {}, c.H, c.W));
  EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
}

TEST_F(Conv2dTest, RejectsBadShapes) {
  auto dx = r3::test::upload({1, 3, 5, 5}, std::vector<float>(75, 1.f));
  auto dw = r3::test::upload({4, 2, 3, 3}, std::vector<float>(72, 1.f));  // wrong Cin
  auto dw_ok = r3::test::upload({4, 3, 3, 3}, std::vector<float>(108, 1.f));
  auto dy = r3::test::poisoned({1, 4, 5, 5});
  auto dy_bad = r3::test::poisoned({1, 4, 3, 3});
  CommandStream cs(ctx());
  EXPECT_THROW(ops::record_conv2d(cs, dx, dw, nullptr, dy, {1, 1, false, nullptr}), Error);
  EXPECT_THROW(ops::record_conv2d(cs, dx, dw_ok, nullptr, dy_bad, {1, 1, false, nullptr}), Error);  // pad 1 keeps 5x5
  EXPECT_THROW(ops::record_conv2d(cs, dx, dw_ok, nullptr, dy, {0, 1, false, nullptr}), Error);      // stride 0
  EXPECT_THROW(ops::record_conv2d(cs, dx, dw_ok, &dx, dy, {1, 1, false, nullptr}), Error);          // bias size
  EXPECT_THROW(ops::record_conv2d(cs, dx, dw_ok, nullptr, dy, {1, 1, false, &dx}), Error);          // residual shape
  EXPECT_EQ(cs.pending(), 0u);
}

TEST_F(Conv2dTest, SplitsBatchesLargerThanOneBinding) {
  // Batches whose tensors pass the binding limit (maxStorageBufferRange, 128 MiB
  // on lavapipe; lowered here to keep the test small) run as one dispatch per
  // item on views, residual included.
  const ConvCase c{3, 5, 6, 12, 17, 3, 3, 1, 1, true, true, true};
  const int64_t Ho = 6, Wo = 12;
  auto x = r3::test::random_floats(size_t(c.B * c.Cin * c.H * c.W), 73);
  auto w = r3::test::random_floats(size_t(c.Cout * c.Cin * 9), 74, -0.3f, 0.3f);
  auto b = r3::test::random_floats(size_t(c.Cout), 75), r = r3::test::random_floats(size_t(c.B * c.Cout * Ho * Wo), 76);
  auto dx = r3::test::upload({c.B, c.Cin, c.H, c.W}, x), dw = r3::test::upload({c.Cout, c.Cin, 3, 3}, w);
  auto db = r3::test::upload({c.Cout}, b), dr = r3::test::upload({c.B, c.Cout, Ho, Wo}, r);
  auto dy = r3::test::poisoned({c.B, c.Cout, Ho, Wo});
  auto r2 = r3::test::random_floats(r.size(), 77);
  auto dr2 = r3::test::upload({c.B, c.Cout, Ho, Wo}, r2);
  ops::set_max_binding_bytes_for_testing(dy.bytes() / 2);
  CommandStream cs(ctx());
  ops::Conv2dParams prm{1, 1, true, &dr};
  prm.residual2 = &dr2;
  ops::record_conv2d(cs, dx, dw, &db, dy, prm);
  ops::set_max_binding_bytes_for_testing(0);
  EXPECT_EQ(cs.pending(), 1u + size_t(c.B));  // weight pack + one conv per item
  cs.submit_and_wait();
  auto ref = conv2d_ref(c, x, w, b, r, Ho, Wo);
  for (size_t i = 0; i < ref.size(); ++i) ref[i] += r2[i];
  auto cmp = compare(dy.download(), ref);
  EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
}

}  // namespace

namespace {

// Every register tile the tuner may choose (runtime/ops/kernel_tuner.h), on odd
// shapes, 1x1 and 3x3, with every fusion.
class Conv2dTuningTest : public r3::test::VulkanTest {};

TEST_F(Conv2dTuningTest, EveryTuningCandidateMatchesReference) {
  const ConvCase cases[] = {
      // Each (case, tile) is its own compiled pipeline (about a second of JIT
      // on lavapipe): a 3x3 and a 1x1 with the fusions, and the 4-channel tiles.
      ConvCase{1, 17, 6, 37, 20, 3, 3, 1, 1, true, true, true},
      ConvCase{1, 17, 3, 61, 20, 1, 1, 1, 0, true, true, true},
      ConvCase{1, 3, 5, 17, 3, 1, 1, 1, 0, true, true, false},  // 3 output channels: the head.4 tiles
  };
  for (const ConvCase& c : cases) {
    const int64_t Wo = ops::conv2d_output_size(c.W, c.kw, c.stride, c.pad);
    for (const auto& cfg : ops::conv2d_candidates(ctx().info(), c.Cout, c.kh, c.kw, c.stride, Wo)) {
      SCOPED_TRACE(::testing::PrintToString(c));
      check_conv_case(ctx(), c, &cfg);
    }
  }
}

}  // namespace
