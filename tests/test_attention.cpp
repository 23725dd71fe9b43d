// Fused attention kernel against a naive double-precision softmax attention.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cmath>
#include <cstdio>

#include "runtime/ops/attention.h"
#include "runtime/ops/linear.h"
#include "runtime/ops/rope2d.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::compare;

namespace {

std::vector<float> attention_ref(const std::vector<float>& q, const std::vector<float>& k, const std::vector<float>& v,
                                 const ops::AttentionParams& a) {
  const int64_t D = a.head_dim, HD = a.num_heads * D;
  std::vector<float> out(size_t(a.batch * a.nq * HD));
  std::vector<double> s(size_t(a.nk));
  for (int64_t b = 0; b < a.batch; ++b)
    for (int64_t h = 0; h < a.num_heads; ++h)
      for (int64_t i = 0; i < a.nq; ++i) {
        const float* qi = &q[size_t((b * a.nq + i) * a.q_stride + a.q_offset + h * D)];
        double mx = -INFINITY;
        for (int64_t j = 0; j < a.nk; ++j) {
          const float* kj = &k[size_t((b * a.nk + j) * a.k_stride + a.k_offset + h * D)];
          double dot = 0;
          for (int64_t d = 0; d < D; ++d) dot += double(qi[d]) * kj[d];
          s[size_t(j)] = dot * a.scale;
          mx = std::max(mx, s[size_t(j)]);
        }
        double sum = 0;
        for (auto& x : s) sum += (x = std::exp(x - mx));
        for (int64_t d = 0; d < D; ++d) {
          double acc = 0;
          for (int64_t j = 0; j < a.nk; ++j) acc += s[size_t(j)] * v[size_t((b * a.nk + j) * a.v_stride + a.v_offset + h * D + d)];
          out[size_t((b * a.nq + i) * HD + h * D + d)] = float(acc / sum);
        }
      }
  return out;
}

struct AttentionCase {
  int64_t batch, heads, head_dim, nq, nk;
  bool fused_qkv;      // self-attention on one [B*N, 3C] tensor (requires nq == nk)
  float range;         // inputs uniform in [-range, range]: large ranges give peaked softmaxes
  int tq = 16, kb = 4; // kernel tiling
};

class AttentionTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<AttentionCase> {};

void run_case(Context& ctx, const AttentionCase& c) {
  const int64_t C = c.heads * c.head_dim;
  // The qkv GEMM output (row = [q | k | v], heads inside each), or separate projections.
  ops::AttentionParams a = c.fused_qkv ? ops::self_attention_params(c.batch, c.nq, c.heads, c.head_dim)
                                       : ops::cross_attention_params(c.batch, c.nq, c.nk, c.heads, c.head_dim);
  a.queries_per_invocation = c.tq;
  a.key_block = c.kb;
  auto out = r3::test::poisoned({c.batch * c.nq, C});
  std::vector<float> ref;
  CommandStream cs(ctx);
  if (c.fused_qkv) {
    auto qkv = r3::test::random_floats(size_t(c.batch * c.nq * 3 * C), 51, -c.range, c.range);
    auto d = r3::test::upload({c.batch * c.nq, 3 * C}, qkv);
    ops::record_attention(cs, d, d, d, out, a);
    cs.submit_and_wait();
    ref = attention_ref(qkv, qkv, qkv, a);
  } else {
    // Cross-attention: separate projq/projk/projv outputs; k and v carry a
    // wider row (stride C + 8, offset 4) to exercise strides and offsets.
    auto q = r3::test::random_floats(size_t(c.batch * c.nq * C), 52, -c.range, c.range);
    auto k = r3::test::random_floats(size_t(c.batch * c.nk * (C + 8)), 53, -c.range, c.range);
    auto v = r3::test::random_floats(size_t(c.batch * c.nk * (C + 8)), 54, -1.f, 1.f);
    a.k_stride = a.v_stride = C + 8;
    a.k_offset = 4;
    a.v_offset = 8;
    auto dq = r3::test::upload({c.batch * c.nq, C}, q);
    auto dk = r3::test::upload({c.batch * c.nk, C + 8}, k), dv = r3::test::upload({c.batch * c.nk, C + 8}, v);
    ops::record_attention(cs, dq, dk, dv, out, a);
    cs.submit_and_wait();
    ref = attention_ref(q, k, v, a);
  }
  auto cmp = compare(out.download(), ref);
  EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
}

TEST_P(AttentionTest, MatchesReference) { run_case(ctx(), GetParam()); }

INSTANTIATE_TEST_SUITE_P(
    Shapes, AttentionTest,
    ::testing::Values(
        AttentionCase{1, 1, 64, 1, 1, true, 1.f}, AttentionCase{1, 2, 64, 3, 3, true, 1.f},
        AttentionCase{2, 3, 64, 17, 17, true, 1.f}, AttentionCase{1, 2, 64, 20, 20, true, 2.f},
        AttentionCase{2, 2, 64, 63, 63, true, 1.f}, AttentionCase{1, 1, 64, 3, 17, false, 1.f},
        AttentionCase{2, 2, 64, 17, 3, false, 1.f}, AttentionCase{1, 3, 64, 20, 63, false, 1.f},
        AttentionCase{2, 1, 64, 63, 20, false, 1.f},
        // peaked softmax: scores up to ~100, exp(score) alone would overflow fp32 past ~88
        AttentionCase{1, 2, 64, 33, 61, false, 4.f}, AttentionCase{1, 2, 64, 20, 20, true, 4.f},
        // other head dims (separate pipelines)
        AttentionCase{1, 2, 16, 19, 23, false, 1.f}, AttentionCase{2, 1, 4, 9, 9, true, 1.f}, AttentionCase{1, 3, 8, 5, 11, false, 2.f},
        // other tilings
        AttentionCase{1, 2, 64, 21, 19, false, 1.f, 1, 1}, AttentionCase{2, 1, 64, 23, 22, true, 1.f, 5, 3},
        // a real-size sequence, one head
        AttentionCase{1, 1, 64, 768, 768, true, 1.f}));

TEST_F(AttentionTest, RejectsBadParams) {
  auto d = r3::test::upload({8, 3 * 64}, std::vector<float>(8 * 3 * 64, 0.5f));
  auto out = r3::test::poisoned({8, 64});
  const ops::AttentionParams a = ops::self_attention_params(1, 8, 1, 64);
  CommandStream cs(ctx());
  EXPECT_NO_THROW(ops::record_attention(cs, d, d, d, out, a));
  auto bad = a;
  bad.nk = 9;  // more keys than rows
  EXPECT_THROW(ops::record_attention(cs, d, d, d, out, bad), Error);
  bad = a;
  bad.v_offset = 130;  // not texel aligned, and past the row
  EXPECT_THROW(ops::record_attention(cs, d, d, d, out, bad), Error);
  bad = a;
  bad.head_dim = 62;
  EXPECT_THROW(ops::record_attention(cs, d, d, d, out, bad), Error);
  auto small_out = r3::test::poisoned({7, 64});
  EXPECT_THROW(ops::record_attention(cs, d, d, d, small_out, a), Error);
  EXPECT_THROW(ops::record_attention(cs, d, d, d, d, a), Error);  // output aliases the input
  cs.submit_and_wait();
}

// croco Attention / CrossAttention composed from the ops as the model will
// use them (linear -> RoPE on q and k in place -> attention -> proj), against a
// double-precision transcription of blocks.py with 2D RoPE (spec 3.2, 3.3).
namespace composed {

using Mat = std::vector<double>;  // row-major

Mat linear(const std::vector<float>& x, const std::vector<float>& w, const std::vector<float>& b, int64_t M,
           int64_t N, int64_t K) {
  Mat y(size_t(M * N));
  for (int64_t m = 0; m < M; ++m)
    for (int64_t n = 0; n < N; ++n) {
      double acc = b[size_t(n)];
      for (int64_t k = 0; k < K; ++k) acc += double(x[size_t(m * K + k)]) * w[size_t(n * K + k)];
      y[size_t(m * N + n)] = acc;
    }
  return y;
}

// RoPE2D on columns [off, off + H*D) of rows of width `stride`, tokens on a grid of width gw.
void rope(Mat& t, int64_t rows, int64_t per_image, int64_t gw, int64_t stride, int64_t off, int64_t H, int64_t D) {
  const int64_t Q = D / 4;
  for (int64_t r = 0; r < rows; ++r) {
    const int64_t n = r % per_image, pos[2] = {n / gw, n % gw};
    for (int64_t h = 0; h < H; ++h)
      for (int64_t half = 0; half < 2; ++half) {
        double* u = &t[size_t(r * stride + off + h * D + half * 2 * Q)];
        for (int64_t i = 0; i < Q; ++i) {
          const double th = double(pos[half]) * std::pow(100.0, -double(i) / double(Q));
          const double a = u[i], b = u[i + Q];
          u[i] = a * std::cos(th) - b * std::sin(th);
          u[i + Q] = b * std::cos(th) + a * std::sin(th);
        }
      }
  }
}

// softmax(q k^T * D^-0.5) v per batch and head; heads concatenated.
Mat attend(const Mat& q, int64_t qs, int64_t qo, const Mat& k, int64_t ks, int64_t ko, const Mat& v, int64_t vs,
           int64_t vo, int64_t B, int64_t nq, int64_t nk, int64_t H, int64_t D) {
  Mat out(size_t(B * nq * H * D));
  std::vector<double> p(static_cast<size_t>(nk));
  for (int64_t b = 0; b < B; ++b)
    for (int64_t h = 0; h < H; ++h)
      for (int64_t i = 0; i < nq; ++i) {
        double mx = -INFINITY, sum = 0;
        for (int64_t j = 0; j < nk; ++j) {
          double dot = 0;
          for (int64_t d = 0; d < D; ++d)
            dot += q[size_t((b * nq + i) * qs + qo + h * D + d)] * k[size_t((b * nk + j) * ks + ko + h * D + d)];
          p[size_t(j)] = dot / std::sqrt(double(D));
          mx = std::max(mx, p[size_t(j)]);
        }
        for (auto& x : p) sum += (x = std::exp(x - mx));
        for (int64_t d = 0; d < D; ++d) {
          double acc = 0;
          for (int64_t j = 0; j < nk; ++j) acc += p[size_t(j)] * v[size_t((b * nk + j) * vs + vo + h * D + d)];
          out[size_t((b * nq + i) * H * D + h * D + d)] = acc / sum;
        }
      }
  return out;
}

std::vector<float> to_float(const Mat& m) { return std::vector<float>(m.begin(), m.end()); }

}  // namespace composed

TEST_F(AttentionTest, ComposedSelfAttentionMatchesCroco) {
  // Two images of a 3 x 5 grid, 2 heads of 64.
  const int64_t B = 2, gh = 3, gw = 5, N = gh * gw, H = 2, D = 64, C = H * D;
  auto x = r3::test::random_floats(size_t(B * N * C), 61);
  auto wqkv = r3::test::random_floats(size_t(3 * C * C), 62, -0.15f, 0.15f), bqkv = r3::test::random_floats(size_t(3 * C), 63);
  auto wp = r3::test::random_floats(size_t(C * C), 64, -0.1f, 0.1f), bp = r3::test::random_floats(size_t(C), 65);
  auto dx = r3::test::upload({B * N, C}, x), dwqkv = r3::test::upload({3 * C, C}, wqkv);
  auto dbqkv = r3::test::upload({3 * C}, bqkv), dwp = r3::test::upload({C, C}, wp), dbp = r3::test::upload({C}, bp);
  auto qkv = r3::test::poisoned({B * N, 3 * C}), att = r3::test::poisoned({B * N, C}), y = r3::test::poisoned({B * N, C});
  CommandStream cs(ctx());
  ops::LinearOptions lo;
  lo.bias = dbqkv;
  ops::record_linear(cs, dx, dwqkv, qkv, lo);
  ops::RopeParams rp;
  rp.batch = B;
  rp.tokens_per_image = N;
  rp.grid_w = gw;
  rp.row_stride = 3 * C;
  rp.col_offset = 0;
  rp.num_heads = 2 * H;  // q and k heads are adjacent: one dispatch rotates both
  rp.head_dim = D;
  ops::record_rope2d(cs, qkv, rp);
  ops::record_attention(cs, qkv, qkv, qkv, att, ops::self_attention_params(B, N, H, D));
  lo.bias = dbp;
  ops::record_linear(cs, att, dwp, y, lo);
  cs.submit_and_wait();

  auto rq = composed::linear(x, wqkv, bqkv, B * N, 3 * C, C);
  composed::rope(rq, B * N, N, gw, 3 * C, 0, H, D);  // q
  composed::rope(rq, B * N, N, gw, 3 * C, C, H, D);  // k
  auto ra = composed::attend(rq, 3 * C, 0, rq, 3 * C, C, rq, 3 * C, 2 * C, B, N, N, H, D);
  auto ry = composed::linear(composed::to_float(ra), wp, bp, B * N, C, C);
  auto cmp = compare(y.download(), composed::to_float(ry));
  EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
}

TEST_F(AttentionTest, ComposedCrossAttentionMatchesCroco) {
  // Queries on a 3 x 5 grid attend to a memory on a 4 x 4 grid (separate projections).
  const int64_t B = 1, qw = 5, nq = 15, kw = 4, nk = 16, H = 2, D = 64, C = H * D;
  auto xq = r3::test::random_floats(size_t(nq * C), 71), xk = r3::test::random_floats(size_t(nk * C), 72);
  std::vector<std::vector<float>> w, b;
  for (uint32_t i = 0; i < 4; ++i) {
    w.push_back(r3::test::random_floats(size_t(C * C), 73 + i, -0.15f, 0.15f));
    b.push_back(r3::test::random_floats(size_t(C), 83 + i));
  }
  auto dxq = r3::test::upload({nq, C}, xq), dxk = r3::test::upload({nk, C}, xk);
  std::vector<DeviceTensor> dw, db;
  for (int i = 0; i < 4; ++i) {
    dw.push_back(r3::test::upload({C, C}, w[size_t(i)]));
    db.push_back(r3::test::upload({C}, b[size_t(i)]));
  }
  auto q = r3::test::poisoned({nq, C}), k = r3::test::poisoned({nk, C}), v = r3::test::poisoned({nk, C});
  auto att = r3::test::poisoned({nq, C}), y = r3::test::poisoned({nq, C});
  CommandStream cs(ctx());
  ops::LinearOptions lo;
  lo.bias = db[0];
  ops::record_linear(cs, dxq, dw[0], q, lo);
  lo.bias = db[1];
  ops::record_linear(cs, dxk, dw[1], k, lo);
  lo.bias = db[2];
  ops::record_linear(cs, dxk, dw[2], v, lo);
  ops::RopeParams rp;
  rp.batch = B;
  rp.row_stride = C;
  rp.num_heads = H;
  rp.head_dim = D;
  rp.tokens_per_image = nq;
  rp.grid_w = qw;
  ops::record_rope2d(cs, q, rp);
  rp.tokens_per_image = nk;
  rp.grid_w = kw;
  ops::record_rope2d(cs, k, rp);
  ops::record_attention(cs, q, k, v, att, ops::cross_attention_params(B, nq, nk, H, D));
  lo.bias = db[3];
  ops::record_linear(cs, att, dw[3], y, lo);
  cs.submit_and_wait();

  auto rq = composed::linear(xq, w[0], b[0], nq, C, C), rk = composed::linear(xk, w[1], b[1], nk, C, C);
  auto rv = composed::linear(xk, w[2], b[2], nk, C, C);
  composed::rope(rq, nq, nq, qw, C, 0, H, D);
  composed::rope(rk, nk, nk, kw, C, 0, H, D);
  auto ra = composed::attend(rq, C, 0, rk, C, 0, rv, C, 0, B, nq, nk, H, D);
  auto ry = composed::linear(composed::to_float(ra), w[3], b[3], nq, C, C);
  auto cmp = compare(y.download(), composed::to_float(ry));
  EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
}

}  // namespace

// Every tiling the tuner may choose (runtime/ops/kernel_tuner.h) is correct:
// self-attention at the model's head size and odd cross-attention shapes.
TEST_F(AttentionTest, EveryTuningCandidateMatchesReference) {
  for (const auto& cfg : ops::attention_candidates(ctx().info())) {
    SCOPED_TRACE(cfg.str());
    const int tq = cfg.get("tq", 0), kb = cfg.get("kb", 0);
    run_case(ctx(), AttentionCase{1, 2, 64, 17, 17, true, 1.f, tq, kb});
    run_case(ctx(), AttentionCase{2, 3, 16, 61, 3, false, 2.f, tq, kb});
    run_case(ctx(), AttentionCase{1, 1, 16, 1, 127, false, 1.f, tq, kb});
  }
}
