// Fused attention kernel against a naive double-precision softmax attention.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cmath>
#include <cstdio>

#include "runtime/ops/attention.h"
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
  ops::AttentionParams a;
  a.batch = c.batch;
  a.num_heads = c.heads;
  a.head_dim = c.head_dim;
  a.nq = c.nq;
  a.nk = c.nk;
  a.scale = float(1.0 / std::sqrt(double(c.head_dim)));
  a.queries_per_invocation = c.tq;
  a.key_block = c.kb;
  auto out = r3::test::poisoned({c.batch * c.nq, C});
  std::vector<float> ref;
  CommandStream cs(ctx);
  if (c.fused_qkv) {
    // The qkv GEMM output: row = [q | k | v], heads inside each.
    auto qkv = r3::test::random_floats(size_t(c.batch * c.nq * 3 * C), 51, -c.range, c.range);
    a.q_stride = a.k_stride = a.v_stride = 3 * C;
    a.q_offset = 0;
    a.k_offset = C;
    a.v_offset = 2 * C;
    auto d = r3::test::upload({c.batch * c.nq, 3 * C}, qkv);
    ops::record_attention(cs, ctx, d, d, d, out, a);
    cs.submit_and_wait();
    ref = attention_ref(qkv, qkv, qkv, a);
  } else {
    // Cross-attention: separate projq/projk/projv outputs; k and v carry a
    // wider row (stride C + 8, offset 4) to exercise strides and offsets.
    auto q = r3::test::random_floats(size_t(c.batch * c.nq * C), 52, -c.range, c.range);
    auto k = r3::test::random_floats(size_t(c.batch * c.nk * (C + 8)), 53, -c.range, c.range);
    auto v = r3::test::random_floats(size_t(c.batch * c.nk * (C + 8)), 54, -1.f, 1.f);
    a.q_stride = C;
    a.k_stride = a.v_stride = C + 8;
    a.q_offset = 0;
    a.k_offset = 4;
    a.v_offset = 8;
    auto dq = r3::test::upload({c.batch * c.nq, C}, q);
    auto dk = r3::test::upload({c.batch * c.nk, C + 8}, k), dv = r3::test::upload({c.batch * c.nk, C + 8}, v);
    ops::record_attention(cs, ctx, dq, dk, dv, out, a);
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
  ops::AttentionParams a;
  a.num_heads = 1;
  a.head_dim = 64;
  a.nq = a.nk = 8;
  a.q_stride = a.k_stride = a.v_stride = 192;
  a.q_offset = 0;
  a.k_offset = 64;
  a.v_offset = 128;
  a.scale = 0.125f;
  CommandStream cs(ctx());
  EXPECT_NO_THROW(ops::record_attention(cs, ctx(), d, d, d, out, a));
  auto bad = a;
  bad.nk = 9;  // more keys than rows
  EXPECT_THROW(ops::record_attention(cs, ctx(), d, d, d, out, bad), Error);
  bad = a;
  bad.v_offset = 130;  // not texel aligned, and past the row
  EXPECT_THROW(ops::record_attention(cs, ctx(), d, d, d, out, bad), Error);
  bad = a;
  bad.head_dim = 62;
  EXPECT_THROW(ops::record_attention(cs, ctx(), d, d, d, out, bad), Error);
  auto small_out = r3::test::poisoned({7, 64});
  EXPECT_THROW(ops::record_attention(cs, ctx(), d, d, d, small_out, a), Error);
  EXPECT_THROW(ops::record_attention(cs, ctx(), d, d, d, d, a), Error);  // output aliases the input
  cs.submit_and_wait();
}

// Real-model shape: encoder self-attention, 16 heads x 768 x 768 x 64
// (2.42 GFLOP). Run with --gtest_also_run_disabled_tests and
// REGIST3R_TEST_VALIDATION=0. R3_ATTN_CFGS="16x4,8x4" (queries per invocation
// x key block) times several tilings in alternating rounds (robust to load);
// R3_ATTN_N changes the token count.
TEST_F(AttentionTest, DISABLED_TimingModelShape) {
  const int64_t H = 16, D = 64, C = H * D;
  const int64_t N = std::getenv("R3_ATTN_N") ? std::atoi(std::getenv("R3_ATTN_N")) : 768;
  ops::AttentionParams a;
  a.num_heads = H;
  a.head_dim = D;
  a.nq = a.nk = N;
  a.q_stride = a.k_stride = a.v_stride = 3 * C;
  a.q_offset = 0;
  a.k_offset = C;
  a.v_offset = 2 * C;
  a.scale = 0.125f;
  std::vector<std::pair<int, int>> cfgs;
  if (const char* e = std::getenv("R3_ATTN_CFGS")) {
    std::string str = e;
    for (size_t pos = 0; pos < str.size();) {
      size_t comma = str.find(',', pos);
      std::string item = str.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
      size_t x = item.find('x');
      if (x != std::string::npos) cfgs.push_back({std::atoi(item.substr(0, x).c_str()), std::atoi(item.substr(x + 1).c_str())});
      if (comma == std::string::npos) break;
      pos = comma + 1;
    }
  }
  if (cfgs.empty()) cfgs.push_back({a.queries_per_invocation, a.key_block});
  auto qkv = r3::test::upload({N, 3 * C}, r3::test::random_floats(size_t(N * 3 * C), 1));
  auto out = r3::test::poisoned({N, C});
  CommandStream cs(ctx(), true);
  std::vector<std::vector<double>> ms(cfgs.size());
  std::vector<double> first_ms(cfgs.size());
  for (int rep = 0; rep < 6; ++rep)
    for (size_t c = 0; c < cfgs.size(); ++c) {
      a.queries_per_invocation = cfgs[c].first;
      a.key_block = cfgs[c].second;
      auto t0 = std::chrono::steady_clock::now();
      ops::record_attention(cs, ctx(), qkv, qkv, qkv, out, a);
      cs.submit_and_wait();
      if (rep == 0) first_ms[c] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      else ms[c].push_back(cs.timings().at(0).ms);
    }
  const double gflop = ops::attention_flops(a) * 1e-9;
  for (size_t c = 0; c < cfgs.size(); ++c) {
    std::sort(ms[c].begin(), ms[c].end());
    std::printf("attention %lldx%lldx%lldx%lld (TQ=%d KB=%d): median %.2f ms, min %.2f ms (%.1f GFLOP/s at min); "
                "first run incl. pipeline build and JIT %.0f ms\n",
                (long long)H, (long long)N, (long long)N, (long long)D, cfgs[c].first, cfgs[c].second,
                ms[c][ms[c].size() / 2], ms[c][0], gflop / (ms[c][0] * 1e-3), first_ms[c]);
  }
}

}  // namespace
