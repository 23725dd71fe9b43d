// The DPT / linear head's layout ops (bilinear x2 upsampling, crop, tokens to
// NCHW, pixel shuffle, ReLU) against host references.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>

#include "runtime/ops/batch_split.h"
#include "runtime/ops/crop.h"
#include "runtime/ops/pixel_shuffle.h"
#include "runtime/ops/relu.h"
#include "runtime/ops/tokens_to_nchw.h"
#include "runtime/ops/upsample_bilinear.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::compare;

namespace {

class DptOpsTest : public r3::test::VulkanTest {};

// PyTorch's CPU upsample_bilinear2d (align_corners=True) step by step in float:
// scale = (in-1)/(out-1), src = scale*dst, x0 = min(floor(src), in-1),
// l = clamp(src-x0, 0, 1), x1 = x0 + (x0 < in-1); rows of the x-interpolation
// weighted by the y weights.
struct Axis {
  std::vector<int64_t> i0, i1;
  std::vector<float> l;
};
Axis torch_axis(int64_t in, int64_t out, bool as_float) {
  Axis a;
  const float scale_f = out > 1 ? float(in - 1) / float(out - 1) : 0.f;
  const double scale_d = out > 1 ? double(in - 1) / double(out - 1) : 0.0;
  for (int64_t d = 0; d < out; ++d) {
    const double src = as_float ? double(scale_f * float(d)) : scale_d * double(d);
    const int64_t x0 = std::min<int64_t>(int64_t(std::floor(src)), in - 1);
    a.i0.push_back(x0);
    a.i1.push_back(x0 + (x0 < in - 1 ? 1 : 0));
    a.l.push_back(as_float ? std::clamp(float(src) - float(x0), 0.f, 1.f) : float(std::clamp(src - double(x0), 0.0, 1.0)));
  }
  return a;
}

std::vector<float> upsample_ref(const std::vector<float>& x, int64_t planes, int64_t H, int64_t W, bool as_float) {
  const Axis ay = torch_axis(H, 2 * H, as_float), ax = torch_axis(W, 2 * W, as_float);
  std::vector<float> y;
  for (int64_t p = 0; p < planes; ++p)
    for (int64_t oy = 0; oy < 2 * H; ++oy)
      for (int64_t ox = 0; ox < 2 * W; ++ox) {
        auto at = [&](int64_t r, int64_t c) { return x[size_t((p * H + r) * W + c)]; };
        const int64_t y0 = ay.i0[size_t(oy)], y1 = ay.i1[size_t(oy)], x0 = ax.i0[size_t(ox)], x1 = ax.i1[size_t(ox)];
        if (as_float) {
          const float lx = ax.l[size_t(ox)], ly = ay.l[size_t(oy)];
          const float top = at(y0, x0) * (1.f - lx) + at(y0, x1) * lx;
          const float bot = at(y1, x0) * (1.f - lx) + at(y1, x1) * lx;
          y.push_back(top * (1.f - ly) + bot * ly);
        } else {
          // Exact align_corners geometry: src = dst * (n-1) / (2n-1).
          const double sy = H > 1 ? double(oy) * double(H - 1) / double(2 * H - 1) : 0.0;
          const double sx = W > 1 ? double(ox) * double(W - 1) / double(2 * W - 1) : 0.0;
          const int64_t fy = std::min<int64_t>(int64_t(sy), H - 1), fx = std::min<int64_t>(int64_t(sx), W - 1);
          const int64_t gy = std::min(fy + 1, H - 1), gx = std::min(fx + 1, W - 1);
          const double ly = sy - double(fy), lx = sx - double(fx);
          const double top = at(fy, fx) * (1 - lx) + at(fy, gx) * lx, bot = at(gy, fx) * (1 - lx) + at(gy, gx) * lx;
          y.push_back(float(top * (1 - ly) + bot * ly));
        }
      }
  return y;
}

TEST_F(DptOpsTest, UpsampleBilinear2xMatchesTorch) {
  const std::vector<std::array<int64_t, 4>> shapes = {{1, 1, 1, 1}, {2, 3, 5, 3}, {1, 17, 17, 5}, {1, 2, 1, 7}, {1, 3, 24, 32}, {2, 2, 3, 6}};
  for (const auto& s : shapes) {
    const int64_t B = s[0], C = s[1], H = s[2], W = s[3];
    auto x = r3::test::random_floats(size_t(B * C * H * W), 51);
    auto dx = r3::test::upload({B, C, H, W}, x);
    auto dy = r3::test::poisoned({B, C, 2 * H, 2 * W});
    CommandStream cs(ctx());
    ops::record_upsample_bilinear2x(cs, dx, dy);
    cs.submit_and_wait();
    auto out = dy.download();
    // Against the exact geometry (double) and against PyTorch's float arithmetic,
    // which the kernel follows to within float rounding of the last multiply-adds.
    auto exact = compare(out, upsample_ref(x, B * C, H, W, false));
    auto torch = compare(out, upsample_ref(x, B * C, H, W, true));
    EXPECT_TRUE(exact.within(1e-6)) << H << "x" << W << ": " << exact.str();
    EXPECT_TRUE(torch.within(2e-7)) << H << "x" << W << ": " << torch.str();
  }
}

TEST_F(DptOpsTest, BatchesLargerThanOneBindingAreSplit) {
  // Above the binding limit (maxStorageBufferRange; lowered here to keep the
  // test small) every op records one dispatch per batch item on views.
  const int64_t B = 3, C = 2, H = 5, W = 4;
  auto x = r3::test::random_floats(size_t(B * C * H * W), 57);
  auto dx = r3::test::upload({B, C, H, W}, x);
  auto up = r3::test::poisoned({B, C, 2 * H, 2 * W}), crop = r3::test::poisoned({B, C, 3, 2});
  ops::set_max_binding_bytes_for_testing(dx.bytes() / 2);
  CommandStream cs(ctx());
  ops::record_upsample_bilinear2x(cs, dx, up);
  ops::record_crop(cs, dx, crop);
  ops::set_max_binding_bytes_for_testing(0);
  EXPECT_EQ(cs.pending(), 2u * B);
  cs.submit_and_wait();
  EXPECT_TRUE(compare(up.download(), upsample_ref(x, B * C, H, W, true)).within(2e-7));
  std::vector<float> ref;
  for (int64_t p = 0; p < B * C; ++p)
    for (int64_t r = 0; r < 3; ++r)
      for (int64_t c = 0; c < 2; ++c) ref.push_back(x[size_t((p * H + r) * W + c)]);
  EXPECT_EQ(crop.download(), ref);
}

TEST_F(DptOpsTest, CropKeepsTopLeft) {
  const std::vector<std::array<int64_t, 6>> shapes = {{2, 3, 5, 4, 4, 4}, {1, 1, 1, 1, 1, 1}, {1, 17, 17, 5, 3, 5}, {1, 2, 6, 9, 6, 1}};
  for (const auto& s : shapes) {
    const int64_t B = s[0], C = s[1], H = s[2], W = s[3], h = s[4], w = s[5];
    auto x = r3::test::random_floats(size_t(B * C * H * W), 52);
    auto dx = r3::test::upload({B, C, H, W}, x);
    auto dy = r3::test::poisoned({B, C, h, w});
    CommandStream cs(ctx());
    ops::record_crop(cs, dx, dy);
    cs.submit_and_wait();
    std::vector<float> ref;
    for (int64_t p = 0; p < B * C; ++p)
      for (int64_t r = 0; r < h; ++r)
        for (int64_t c = 0; c < w; ++c) ref.push_back(x[size_t((p * H + r) * W + c)]);
    EXPECT_EQ(dy.download(), ref) << dx.shape_str() << " -> " << dy.shape_str();
  }
  auto dx = r3::test::upload({1, 2, 3, 3}, std::vector<float>(18, 1.f));
  auto dy = r3::test::poisoned({1, 2, 4, 3});
  CommandStream cs(ctx());
  EXPECT_THROW(ops::record_crop(cs, dx, dy), Error);
}

TEST_F(DptOpsTest, TokensToNchwTransposes) {
  const std::vector<std::array<int64_t, 4>> shapes = {{2, 3, 5, 17}, {1, 1, 1, 1}, {1, 7, 9, 3}, {1, 24, 32, 20}};
  for (const auto& s : shapes) {
    const int64_t B = s[0], h = s[1], w = s[2], C = s[3], N = h * w;
    auto x = r3::test::random_floats(size_t(B * N * C), 53);
    auto dx = r3::test::upload({B, N, C}, x);
    auto dy = r3::test::poisoned({B, C, h, w});
    CommandStream cs(ctx());
    ops::record_tokens_to_nchw(cs, dx, dy);
    cs.submit_and_wait();
    std::vector<float> ref(size_t(B * C * N));
    for (int64_t b = 0; b < B; ++b)
      for (int64_t n = 0; n < N; ++n)
        for (int64_t c = 0; c < C; ++c) ref[size_t((b * C + c) * N + n)] = x[size_t((b * N + n) * C + c)];
    EXPECT_EQ(dy.download(), ref) << dx.shape_str();
  }
  auto dx = r3::test::upload({1, 6, 2}, std::vector<float>(12, 1.f));
  auto dy = r3::test::poisoned({1, 2, 2, 2});
  CommandStream cs(ctx());
  EXPECT_THROW(ops::record_tokens_to_nchw(cs, dx, dy), Error);
}

TEST_F(DptOpsTest, PixelShuffleFromTokens) {
  // {B, h, w, C, r}; the linear head is C=4, r=16.
  const std::vector<std::array<int64_t, 5>> shapes = {{2, 2, 3, 4, 4}, {1, 1, 1, 1, 1}, {1, 3, 5, 3, 2}, {1, 1, 2, 4, 16}};
  for (const auto& s : shapes) {
    const int64_t B = s[0], h = s[1], w = s[2], C = s[3], r = s[4];
    auto x = r3::test::random_floats(size_t(B * h * w * C * r * r), 54);
    auto dx = r3::test::upload({B, h * w, C * r * r}, x);
    auto dy = r3::test::poisoned({B, C, h * r, w * r});
    CommandStream cs(ctx());
    ops::record_pixel_shuffle(cs, dx, dy, int(r));
    cs.submit_and_wait();
    // PyTorch: f = x.transpose(1,2).view(B, C*r*r, h, w); pixel_shuffle(f, r).
    std::vector<float> ref(size_t(B * C * h * r * w * r));
    for (int64_t b = 0; b < B; ++b)
      for (int64_t c = 0; c < C; ++c)
        for (int64_t oy = 0; oy < h * r; ++oy)
          for (int64_t ox = 0; ox < w * r; ++ox) {
            const int64_t ch = c * r * r + (oy % r) * r + (ox % r), tok = (oy / r) * w + ox / r;
            ref[size_t(((b * C + c) * h * r + oy) * w * r + ox)] = x[size_t((b * h * w + tok) * C * r * r + ch)];
          }
    EXPECT_EQ(dy.download(), ref) << dx.shape_str() << " r=" << r;
  }
}

TEST_F(DptOpsTest, Relu) {
  for (int64_t n : {1, 17, 64, 1003}) {
    auto x = r3::test::random_floats(size_t(n), 55);
    auto dx = r3::test::upload({n}, x);
    auto dy = r3::test::poisoned({n});
    CommandStream cs(ctx());
    ops::record_relu(cs, dx, dy);
    cs.submit_and_wait();
    std::vector<float> ref;
    for (float v : x) ref.push_back(std::max(v, 0.f));
    EXPECT_EQ(dy.download(), ref) << n;
  }
}

}  // namespace

