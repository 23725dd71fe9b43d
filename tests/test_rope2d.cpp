// 2D RoPE kernel against a double-precision reference of croco's RoPE2D
// (rotate_half pairing i <-> i + D/4 inside each half; y first, x second).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "runtime/ops/rope2d.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::compare;

namespace {

enum class Variant { Correct, Interleaved, SwappedAxes };

// Applies the rotation to a copy of `t` (rows x row_stride floats).
std::vector<float> rope_ref(std::vector<float> t, const ops::RopeParams& p, Variant variant = Variant::Correct) {
  const int64_t D = p.head_dim, Q = D / 4;
  for (int64_t row = 0; row < p.batch * p.tokens_per_image; ++row) {
    const int64_t n = row % p.tokens_per_image;
    for (int64_t h = 0; h < p.num_heads; ++h)
      for (int64_t half = 0; half < 2; ++half) {
        int64_t pos = half == 0 ? n / p.grid_w : n % p.grid_w;
        if (variant == Variant::SwappedAxes) pos = half == 1 ? n / p.grid_w : n % p.grid_w;
        float* u = &t[size_t(row * p.row_stride + p.col_offset + h * D + half * 2 * Q)];
        std::vector<double> src(u, u + 2 * Q);
        for (int64_t i = 0; i < Q; ++i) {
          const double theta = double(pos) * std::pow(double(p.base), -double(i) / double(Q));
          const double c = std::cos(theta), s = std::sin(theta);
          // Interleaved is the common LLM convention, wrong here: pairs (2i, 2i+1).
          const int64_t a = variant == Variant::Interleaved ? 2 * i : i;
          const int64_t b = variant == Variant::Interleaved ? 2 * i + 1 : i + Q;
          u[a] = float(src[size_t(a)] * c - src[size_t(b)] * s);
          u[b] = float(src[size_t(b)] * c + src[size_t(a)] * s);
        }
      }
  }
  return t;
}

// Values inside the rotated column range, row by row.
std::vector<float> rotated_part(const std::vector<float>& t, const ops::RopeParams& p) {
  std::vector<float> out;
  const int64_t w = p.num_heads * p.head_dim;
  for (int64_t row = 0; row < p.batch * p.tokens_per_image; ++row) {
    auto first = t.begin() + row * p.row_stride + p.col_offset;
    out.insert(out.end(), first, first + w);
  }
  return out;
}

struct RopeCase {
  int64_t batch, grid_h, grid_w, heads, head_dim, row_stride, col_offset;
};

class Rope2dTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<RopeCase> {
 protected:
  // Runs the kernel; checks the rotated range against the reference and every
  // other value bit for bit. Returns the device result.
  std::vector<float> run_and_check(const ops::RopeParams& p, uint32_t seed, const DeviceTensor* table = nullptr) {
    const int64_t rows = p.batch * p.tokens_per_image;
    auto host = r3::test::random_floats(size_t(rows * p.row_stride), seed);
    auto dt = r3::test::upload({rows, p.row_stride}, host);
    ops::RopeParams q = p;
    q.table = table;
    CommandStream cs(ctx());
    ops::record_rope2d(cs, dt, q);
    cs.submit_and_wait();
    auto out = dt.download();
    auto ref = rope_ref(host, p);
    auto cmp = compare(rotated_part(out, p), rotated_part(ref, p));
    EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
    size_t untouched_diff = 0;
    for (int64_t row = 0; row < rows; ++row)
      for (int64_t c = 0; c < p.row_stride; ++c) {
        if (c >= p.col_offset && c < p.col_offset + p.num_heads * p.head_dim) continue;
        const size_t i = size_t(row * p.row_stride + c);
        if (std::memcmp(&out[i], &host[i], 4) != 0) ++untouched_diff;
      }
    EXPECT_EQ(untouched_diff, 0u) << "values outside the rotated columns changed";
    // The data discriminate the pairing and the axis order: the wrong
    // conventions are far from the result (for grids with more than one
    // position along each rotated axis).
    if (p.head_dim > 4 && (p.tokens_per_image / p.grid_w > 1 || p.grid_w > 1)) {  // D=4: both conventions pair (0,1)
      auto wrong = compare(rotated_part(out, p), rotated_part(rope_ref(host, p, Variant::Interleaved), p));
      EXPECT_GT(wrong.rel, 1e-3) << "interleaved pairing not distinguishable";
    }
    if (p.tokens_per_image / p.grid_w != p.grid_w) {
      auto swapped = compare(rotated_part(out, p), rotated_part(rope_ref(host, p, Variant::SwappedAxes), p));
      EXPECT_GT(swapped.rel, 1e-3) << "swapped y/x not distinguishable";
    }
    return out;
  }
};

ops::RopeParams params_of(const RopeCase& c) {
  ops::RopeParams p;
  p.batch = c.batch;
  p.tokens_per_image = c.grid_h * c.grid_w;
  p.grid_w = c.grid_w;
  p.row_stride = c.row_stride;
  p.col_offset = c.col_offset;
  p.num_heads = c.heads;
  p.head_dim = c.head_dim;
  p.base = 100.f;
  return p;
}

TEST_P(Rope2dTest, MatchesReference) {
  auto c = GetParam();
  run_and_check(params_of(c), 7);
}

INSTANTIATE_TEST_SUITE_P(
    Shapes, Rope2dTest,
    ::testing::Values(
        // fused qkv rows [B*N, 3C]: q at 0, k at C (vector path)
        RopeCase{2, 4, 5, 2, 64, 3 * 128, 0}, RopeCase{2, 4, 5, 2, 64, 3 * 128, 128},
        // projq/projk rows [B*N, C]
        RopeCase{1, 3, 7, 3, 16, 48, 0},
        // scalar path: D/4 not a multiple of 4, odd strides and offsets
        RopeCase{1, 5, 4, 1, 4, 4, 0}, RopeCase{3, 2, 3, 2, 8, 21, 3}, RopeCase{1, 1, 17, 3, 12, 61, 11},
        RopeCase{1, 17, 1, 1, 24, 25, 1},
        // a 512x384-style grid (24 x 32 tokens), 16 heads of 64 on k of a fused qkv
        RopeCase{1, 24, 32, 16, 64, 3072, 1024}));

TEST_F(Rope2dTest, PrecomputedTableGivesTheSameResult) {
  RopeCase c{2, 6, 5, 2, 32, 3 * 64, 64};
  auto p = params_of(c);
  auto own = run_and_check(p, 9);
  auto table = ops::make_rope2d_table(ctx(), 10, p.head_dim, p.base);  // more positions than needed is fine
  auto shared = run_and_check(p, 9, &table);
  EXPECT_EQ(0, std::memcmp(own.data(), shared.data(), own.size() * 4));
}

TEST_F(Rope2dTest, RejectsBadParams) {
  auto dt = r3::test::upload({20, 64}, std::vector<float>(20 * 64, 1.f));
  CommandStream cs(ctx());
  RopeCase c{1, 4, 5, 1, 64, 64, 0};
  auto p = params_of(c);
  auto bad = p;
  bad.head_dim = 6;
  EXPECT_THROW(ops::record_rope2d(cs, dt, bad), Error);
  bad = p;
  bad.col_offset = 4;  // past the row
  EXPECT_THROW(ops::record_rope2d(cs, dt, bad), Error);
  bad = p;
  bad.grid_w = 3;  // 20 tokens are not a multiple of 3
  EXPECT_THROW(ops::record_rope2d(cs, dt, bad), Error);
  bad = p;
  bad.batch = 2;  // more rows than the tensor holds
  EXPECT_THROW(ops::record_rope2d(cs, dt, bad), Error);
  auto small_table = ops::make_rope2d_table(ctx(), 4, 64, 100.f);  // grid needs 5 positions
  bad = p;
  bad.table = &small_table;
  EXPECT_THROW(ops::record_rope2d(cs, dt, bad), Error);
}

}  // namespace
