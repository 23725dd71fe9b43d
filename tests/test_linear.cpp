// GEMM / Linear kernel against a naive double-precision reference.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <tuple>

#include "runtime/ops/linear.h"
#include "runtime/ops/linear_shader.h"
#include "runtime/ops/op_util.h"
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

// One Linear call: the variant, the shape, the epilogue, the weight's layout
// and storage; with its reference check below.
struct VariantCase {
  ops::GemmVariant variant;
  int64_t M, N, K;
  bool bias, gelu, residual;
  bool packed = true, f16 = false;  // packed weight (float16 texels), or the PyTorch layout
  ops::SmemTile tile{};
};

std::string variant_case_name(const ::testing::TestParamInfo<VariantCase>& info) {
  const auto& c = info.param;
  std::string n = std::string(c.variant == ops::GemmVariant::CpuTiled ? "CpuTiled" : "Smem") + "_" +
                  std::to_string(c.M) + "x" + std::to_string(c.N) + "x" + std::to_string(c.K) + (c.bias ? "_bias" : "") +
                  (c.gelu ? "_gelu" : "") + (c.residual ? "_res" : "") + (!c.packed ? "_torch" : c.f16 ? "_f16" : "");
  if (c.tile.bm || c.tile.bn || c.tile.bk || c.tile.tm || c.tile.tn)
    n += "_t" + std::to_string(c.tile.bm) + "_" + std::to_string(c.tile.bn) + "_" + std::to_string(c.tile.bk) + "_" +
         std::to_string(c.tile.tm) + "_" + std::to_string(c.tile.tn);
  return n;
}

// Runs one case with `variant` (overriding c.variant) and compares with the reference.
// `tiles`: tile options to force as well (tile_m, tile_n, interleave, smem).
// `seed`: the random inputs (x, w, b, r from seed, seed+1, seed+2, seed+3).
void check_linear_case(Context& ctx, const VariantCase& c, ops::GemmVariant variant,
                       const ops::LinearOptions* tiles = nullptr, uint32_t seed = 41) {
  auto x = r3::test::random_floats(size_t(c.M * c.K), seed);
  auto w = r3::test::random_floats(size_t(c.N * c.K), seed + 1, -0.1f, 0.1f);
  auto b = r3::test::random_floats(size_t(c.N), seed + 2);
  auto r = r3::test::random_floats(size_t(c.M * c.N), seed + 3);
  auto dx = r3::test::upload({c.M, c.K}, x);
  auto db = r3::test::upload({c.N}, b), dr = r3::test::upload({c.M, c.N}, r);
  auto dy = r3::test::poisoned({c.M, c.N});
  ops::LinearOptions opt;
  if (c.bias) opt.bias = db;
  opt.activation = c.gelu ? ops::Activation::Gelu : ops::Activation::None;
  if (c.residual) opt.residual = dr;
  opt.variant = variant;
  opt.smem = c.tile;
  if (tiles) {
    opt.tile_m = tiles->tile_m, opt.tile_n = tiles->tile_n, opt.interleave = tiles->interleave;
    opt.unroll_activation = tiles->unroll_activation;
    opt.smem = tiles->smem;
  }
  CommandStream cs(ctx);
  DeviceTensor dw;
  ops::PackedLinearWeight pw;
  if (!c.packed) {
    dw = r3::test::upload({c.N, c.K}, w);
    ops::record_linear(cs, dx, dw, dy, opt);
  } else if (c.f16) {
    // The model's float16 weights: packed on the host, stored as float16; the
    // reference uses the rounded values.
    auto packed = ops::pack_linear_weight(w, c.N, c.K);
    pw.packed = r3::test::upload_f16({(c.K + 3) / 4, ops::linear_packed_columns(c.N), 4}, packed);
    pw.n = c.N, pw.k = c.K;
    w = ops::unpack_linear_weight(packed, c.N, c.K);
    ops::record_linear(cs, dx, pw, dy, opt);
  } else {
    pw = ops::upload_packed_linear_weight(ctx, w, c.N, c.K);
    ops::record_linear(cs, dx, pw, dy, opt);
  }
  cs.submit_and_wait();
  auto ref = linear_ref(x, w, c.bias ? &b : nullptr, c.gelu, c.residual ? &r : nullptr, c.M, c.N, c.K);
  auto cmp = compare(dy.download(), ref);
  EXPECT_TRUE(cmp.within(1e-5)) << ops::gemm_variant_name(variant) << " " << c.M << "x" << c.N << "x" << c.K
                                << (tiles ? " tiles " + std::to_string(opt.tile_m) + "x" + std::to_string(opt.tile_n) +
                                                " il " + std::to_string(opt.interleave)
                                          : std::string()) << ": " << cmp.str();
}

struct LinearCase {
  int64_t M, N, K;
  bool bias, gelu, residual;
};

class LinearTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<LinearCase> {};

TEST_P(LinearTest, MatchesReference) {
  const auto& c = GetParam();
  // The PyTorch weight layout [N, K].
  check_linear_case(ctx(), {ops::GemmVariant::Auto, c.M, c.N, c.K, c.bias, c.gelu, c.residual, false}, ops::GemmVariant::Auto,
                    nullptr, 1);
}

INSTANTIATE_TEST_SUITE_P(
    Shapes, LinearTest,
    ::testing::Values(LinearCase{1, 1, 1, true, false, false}, LinearCase{3, 17, 61, true, false, false},
                      LinearCase{17, 3, 127, false, false, false}, LinearCase{61, 127, 3, true, true, false},
                      LinearCase{127, 61, 17, true, false, true}, LinearCase{20, 769, 64, true, false, true},
                      LinearCase{63, 96, 768, true, false, false}, LinearCase{768, 64, 96, true, false, false},
                      LinearCase{5, 7, 768, false, true, true}, LinearCase{196, 61, 64, true, false, true}));

// Packed-weight path (host packing, as at model load) on odd shapes, every
// fusion combination, K both multiple of 4 and not.
struct PackedCase {
  int64_t M, N, K;
  bool bias, gelu, residual;
  int tile_m = 0, tile_n = 0;  // 0: by device
};

class PackedLinearTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<PackedCase> {};

TEST_P(PackedLinearTest, MatchesReference) {
  const auto& c = GetParam();
  ops::LinearOptions tiles;
  tiles.tile_m = c.tile_m, tiles.tile_n = c.tile_n;
  check_linear_case(ctx(), {ops::GemmVariant::Auto, c.M, c.N, c.K, c.bias, c.gelu, c.residual, true}, ops::GemmVariant::Auto,
                    &tiles, 11);
}

INSTANTIATE_TEST_SUITE_P(
    Shapes, PackedLinearTest,
    ::testing::Values(PackedCase{1, 1, 1, true, false, false}, PackedCase{3, 17, 61, true, true, true},
                      PackedCase{17, 3, 127, false, false, false}, PackedCase{61, 127, 3, true, true, false, 8, 8},
                      PackedCase{127, 61, 17, true, false, true}, PackedCase{20, 769, 64, true, true, true},
                      PackedCase{63, 96, 768, true, false, false}, PackedCase{196, 48, 256, true, false, false},
                      PackedCase{768, 40, 128, false, false, true}, PackedCase{5, 769, 127, false, true, true},
                      // Tiles other devices use (and odd row tiles), tested here on whatever device runs.
                      PackedCase{61, 127, 64, true, true, true, 8, 8}, PackedCase{17, 33, 20, true, false, true, 4, 4},
                      PackedCase{63, 61, 36, true, false, false, 7, 16}));

// Every column order of the tiled kernel (0 adjacent, 1 interleaved, 2
// interleaved groups of 4) with both epilogues: N % 4 == 0 takes the vec4
// epilogue (il 0 and 2), N % 4 != 0 and il 1 the scalar one; partial column
// blocks (N not a multiple of 8 * TN) and partial row tiles included.
TEST_F(PackedLinearTest, EveryColumnOrderMatchesReference) {
  struct Shape { int64_t M, N, K; };
  for (Shape sh : {Shape{29, 136, 36}, Shape{5, 130, 12}, Shape{3, 36, 8}})
    for (int tn : {8, 16})
      for (int il : {0, 1, 2})
        for (int fusion = 1; fusion < 3; ++fusion) {  // residual only; bias + GELU + residual
          ops::LinearOptions tiles;
          tiles.tile_m = 7, tiles.tile_n = tn, tiles.interleave = il;
          tiles.unroll_activation = (tn == 8) ? 1 : 0;  // both GELU epilogues
          const bool bias = fusion == 2, gelu = fusion == 2, residual = true;
          check_linear_case(ctx(), {ops::GemmVariant::Auto, sh.M, sh.N, sh.K, bias, gelu, residual, true},
                            ops::GemmVariant::Auto, &tiles, 5 + uint32_t(fusion));
        }
}

// The vec4 epilogue reads a float16 bias as RGBA16F texels.
TEST_F(PackedLinearTest, Float16BiasInTheVec4Epilogue) {
  const int64_t M = 9, N = 136, K = 20;
  auto x = r3::test::random_floats(size_t(M * K), 3);
  auto w = r3::test::random_floats(size_t(N * K), 4, -0.1f, 0.1f);
  auto b = r3::test::random_floats(size_t(N), 5);
  std::vector<float> b16 = b;
  auto db = r3::test::upload_f16({N}, b16);
  auto dx = r3::test::upload({M, K}, x);
  auto pw = ops::upload_packed_linear_weight(ctx(), w, N, K);
  auto dy = r3::test::poisoned({M, N});
  ops::LinearOptions opt;
  opt.bias = db;
  CommandStream cs(ctx());
  ops::record_linear(cs, dx, pw, dy, opt);
  cs.submit_and_wait();
  auto cmp = compare(dy.download(), linear_ref(x, w, &b16, false, nullptr, M, N, K));
  EXPECT_TRUE(cmp.within(1e-5)) << cmp.str();
}

TEST_F(PackedLinearTest, DevicePackMatchesHostPack) {
  for (auto [N, K] : {std::pair<int64_t, int64_t>{17, 61}, {64, 128}, {1, 3}}) {
    auto w = r3::test::random_floats(size_t(N * K), 31);
    auto dw = r3::test::upload({N, K}, w);
    CommandStream cs(ctx());
    auto pw = ops::record_pack_linear_weight(cs, dw);
    cs.submit_and_wait();
    EXPECT_EQ(pw.n, N);
    EXPECT_EQ(pw.k, K);
    EXPECT_EQ(pw.packed.download(), ops::pack_linear_weight(w, N, K)) << N << "x" << K;
  }
}

TEST(LinearWeightPack, LayoutAndRoundTrip) {
  const int64_t N = 19, K = 10;  // NP = 32, K4 = 3 (two zero floats of K padding)
  std::vector<float> w(size_t(N * K));
  for (int64_t n = 0; n < N; ++n)
    for (int64_t k = 0; k < K; ++k) w[size_t(n * K + k)] = float(1 + n * 100 + k);
  auto p = ops::pack_linear_weight(w, N, K);
  ASSERT_EQ(ops::linear_packed_columns(N), 32);
  ASSERT_EQ(int64_t(p.size()), ops::linear_packed_size(N, K));
  ASSERT_EQ(int64_t(p.size()), 3 * 32 * 4);
  // Texel (k/4)*NP + s holds W[n, 4(k/4) .. 4(k/4)+3] for the column n of slot
  // s: slot 8c + l holds column 4l + c (so slots 0..7 hold columns 0, 4, .., 28
  // and slot 9 column 5); everything else is zero.
  EXPECT_EQ(ops::linear_pack_slot(5), 9);
  EXPECT_EQ(ops::linear_pack_slot(28), 7);
  EXPECT_EQ(ops::linear_pack_slot(32 + 5), 32 + 9);
  for (int64_t n = 0; n < 96; ++n) EXPECT_EQ(ops::linear_pack_column(ops::linear_pack_slot(n)), n);
  size_t nonzero = 0;
  for (int64_t t = 0; t < 3 * 32; ++t)
    for (int c = 0; c < 4; ++c) {
      const int64_t s = t % 32, n = 4 * (s % 8) + s / 8, k = (t / 32) * 4 + c;
      const float expect = n < N && k < K ? w[size_t(n * K + k)] : 0.f;
      EXPECT_EQ(p[size_t(t * 4 + c)], expect) << "texel " << t << " lane " << c;
      nonzero += p[size_t(t * 4 + c)] != 0.f;
    }
  EXPECT_EQ(nonzero, size_t(N * K));
  EXPECT_EQ(ops::unpack_linear_weight(p, N, K), w);
  EXPECT_THROW(ops::pack_linear_weight(w, N, K + 1), Error);
  EXPECT_THROW(ops::unpack_linear_weight(std::vector<float>(7), N, K), Error);
}

// The packers write every value, padding included, into memory that holds
// anything (weights are packed straight into freshly mapped device memory),
// and the float16 packer gives the float16 rounding of the float32 layout.
TEST(LinearWeightPack, WritesEveryValueAndConvertsToF16) {
  for (auto [N, K] : {std::pair<int64_t, int64_t>{1, 1}, {3, 17}, {17, 3}, {61, 127}, {127, 61}, {16, 8}}) {
    auto w = r3::test::random_floats(size_t(N * K), 7);
    const auto ref = ops::pack_linear_weight(w, N, K);
    std::vector<float> f32(ref.size(), std::nanf(""));
    ops::pack_linear_weight_into(w.data(), N, K, f32.data());
    EXPECT_EQ(std::memcmp(f32.data(), ref.data(), ref.size() * 4), 0) << N << "x" << K;
    std::vector<uint16_t> want(ref.size()), got(ref.size(), 0x7e00);  // f16 NaN
    floats_to_halves(ref.data(), want.data(), ref.size());
    ops::pack_linear_weight_to_f16(w.data(), N, K, got.data());
    EXPECT_EQ(got, want) << N << "x" << K;
  }
}

TEST_F(PackedLinearTest, RejectsMismatchedShapes) {
  auto dx = r3::test::upload({4, 8}, std::vector<float>(32, 1.f));
  auto pw = ops::upload_packed_linear_weight(ctx(), std::vector<float>(21, 1.f), 3, 7);
  auto dy = r3::test::poisoned({4, 3});
  CommandStream cs(ctx());
  EXPECT_THROW(ops::record_linear(cs, dx, pw, dy), Error);  // K 8 vs 7
  auto dx9 = r3::test::upload({4, 9}, std::vector<float>(36, 1.f));
  auto bad = pw;
  bad.k = 9;  // shapes agree, but the packed tensor is too small for K = 9
  EXPECT_THROW(ops::record_linear(cs, dx9, bad, dy), Error);
}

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
  ops::record_linear(cs, dx, dw, dy, opt);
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
  EXPECT_THROW(ops::record_linear(cs, dx, dw, dy), Error);
}

// GEMM variants (issue #6), each forced, against the naive reference. Every
// variant the device can run is checked; one it cannot run is skipped with the
// reason (a skip, reported as such, never a pass). On lavapipe the
// shared-memory (GPU) variant runs correctly but slowly.
class GemmVariantTest : public r3::test::VulkanTest, public ::testing::WithParamInterface<VariantCase> {};

TEST_P(GemmVariantTest, MatchesReference) {
  const auto& c = GetParam();
  if (auto why = ops::gemm_variant_unavailable(ctx().info(), c.variant); !why.empty())
    GTEST_SKIP() << ops::gemm_variant_name(c.variant) << " GEMM not run: " << why;
  check_linear_case(ctx(), c, c.variant);
}

// The shapes of the test list above (rows 1, 3, 17, 61, 127, 196, 768; odd N
// and K; every epilogue; float16 packed weights; the PyTorch layout) and, for
// the shared-memory variant, tiles other than the default.
std::vector<VariantCase> variant_cases() {
  using V = ops::GemmVariant;
  std::vector<VariantCase> out;
  const V s = V::SharedMemory;
  out.push_back({s, 1, 1, 1, true, false, false});
  out.push_back({s, 3, 17, 61, true, true, true});
  out.push_back({s, 17, 3, 127, false, false, false, true, true});
  out.push_back({s, 61, 127, 3, true, true, false});
  out.push_back({s, 127, 61, 17, true, false, true, true, true});
  out.push_back({s, 196, 48, 256, true, false, true});
  out.push_back({s, 768, 40, 128, false, false, true, true, true});
  out.push_back({s, 20, 769, 64, true, true, true, true, true});
  out.push_back({s, 63, 96, 768, true, false, false});
  out.push_back({s, 5, 33, 36, true, true, true, false});   // PyTorch layout, K % 4 == 0
  out.push_back({s, 17, 61, 19, true, false, true, false});  // PyTorch layout, odd K
  // The tiled kernel forced: on CPU devices Auto already runs it on the lists
  // above (each new tile shape costs lavapipe seconds of JIT), so a few cases
  // for GPUs, where Auto runs the shared-memory kernel.
  const V t = V::CpuTiled;
  out.push_back({t, 3, 17, 61, true, true, true});
  out.push_back({t, 127, 61, 17, true, false, true, true, true});
  out.push_back({t, 20, 769, 64, true, true, true, true, true});
  out.push_back({t, 17, 61, 19, true, false, true, false});
  out.push_back({s, 61, 127, 64, true, false, true, true, false, {128, 128, 16, 8, 8}});  // largest sub-tile
  out.push_back({s, 127, 61, 17, true, false, true, true, true, {16, 32, 4, 1, 2}});     // smallest K step
  out.push_back({s, 63, 70, 130, false, true, false, true, false, {32, 16, 32, 4, 1}});  // long K step, odd tail
  out.push_back({s, 40, 50, 60, true, false, true, false, false, {24, 40, 8, 3, 5}});    // odd sub-tiles
  return out;
}

INSTANTIATE_TEST_SUITE_P(Variants, GemmVariantTest, ::testing::ValuesIn(variant_cases()), variant_case_name);

// Records a 4x8 by 3x8 Linear with `opt` (for tests of what a variant refuses).
void record_small_linear(Context& ctx, const ops::LinearOptions& opt) {
  auto dx = r3::test::upload({4, 8}, std::vector<float>(32, 1.f));
  auto pw = ops::upload_packed_linear_weight(ctx, std::vector<float>(24, 1.f), 3, 8);
  auto dy = r3::test::poisoned({4, 3});
  CommandStream cs(ctx);
  ops::record_linear(cs, dx, pw, dy, opt);
}

// Cooperative matrices: a separate test, so that a device without them shows
// one visible skip naming the missing capability.
TEST_F(GemmVariantTest, CoopMatrixMatchesReference) {
  const auto why = ops::gemm_variant_unavailable(ctx().info(), ops::GemmVariant::CoopMatrix);
  if (!why.empty()) {
    // Forcing it must refuse, not fall back silently to another kernel.
    ops::LinearOptions opt;
    opt.variant = ops::GemmVariant::CoopMatrix;
    EXPECT_THROW(record_small_linear(ctx(), opt), Error);
    GTEST_SKIP() << "cooperative-matrix GEMM not run: " << why;
  }
  for (const auto& c : variant_cases())
    if (c.variant == ops::GemmVariant::SharedMemory && !c.tile.bm) check_linear_case(ctx(), c, ops::GemmVariant::CoopMatrix);
}

TEST(GemmVariant, AutoPicksByDevice) {
  DeviceInfo cpu, gpu;
  cpu.type = VK_PHYSICAL_DEVICE_TYPE_CPU;
  gpu.type = VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU;
  ops::LinearOptions o;
  EXPECT_EQ(ops::resolve_gemm_variant(cpu, o), ops::GemmVariant::CpuTiled);
  EXPECT_EQ(ops::resolve_gemm_variant(gpu, o), ops::GemmVariant::SharedMemory);
  o.tile_m = 8;  // a register tile means the tiled kernel
  EXPECT_EQ(ops::resolve_gemm_variant(gpu, o), ops::GemmVariant::CpuTiled);
  o.variant = ops::GemmVariant::SharedMemory;  // forced wins
  EXPECT_EQ(ops::resolve_gemm_variant(cpu, o), ops::GemmVariant::SharedMemory);
  EXPECT_NE(ops::gemm_variant_unavailable(gpu, ops::GemmVariant::CoopMatrix).find("device lacks VK_KHR_cooperative_matrix"),
            std::string::npos);
  for (auto v : {ops::GemmVariant::Auto, ops::GemmVariant::CpuTiled, ops::GemmVariant::SharedMemory,
                 ops::GemmVariant::CoopMatrix})
    EXPECT_EQ(ops::parse_gemm_variant(ops::gemm_variant_name(v)), v);
  EXPECT_THROW(ops::parse_gemm_variant("tensor-cores"), Error);
}

TEST(GemmVariant, SharedMemoryTilesFitTheDevice) {
  DeviceInfo d;
  d.max_workgroup_invocations = 1024, d.max_workgroup_size[0] = 1024, d.max_shared_memory = 32768;
  auto t = ops::resolve_smem_tile(d, 768, {});
  EXPECT_EQ(t.bm, 64);
  EXPECT_EQ(t.bn, 64);
  EXPECT_EQ((t.bm / t.tm) * (t.bn / t.tn), 256);
  EXPECT_EQ(ops::resolve_smem_tile(d, 3, {}).bm, 32);  // short inputs: half-height blocks
  // A small device: the defaults shrink to its limits.
  d.max_workgroup_invocations = d.max_workgroup_size[0] = 128;
  d.max_shared_memory = 4096;
  t = ops::resolve_smem_tile(d, 768, {});
  EXPECT_LE((t.bm / t.tm) * (t.bn / t.tn), 128);
  EXPECT_LE((t.bk * (t.bm + 1) + t.bk * t.bn) * 4, 4096);
  EXPECT_EQ(t.bm % t.tm, 0);
  EXPECT_EQ(t.bk % 4, 0);
  // Forced tiles past the limits, or malformed, are refused by name.
  EXPECT_THROW(ops::resolve_smem_tile(d, 768, {128, 128, 16, 8, 8}), Error);  // 17 KB of shared memory
  EXPECT_THROW(ops::resolve_smem_tile(d, 768, {64, 64, 16, 2, 2}), Error);    // 1024 invocations
  EXPECT_THROW(ops::resolve_smem_tile(d, 768, {64, 64, 6, 4, 4}), Error);     // BK not a multiple of 4
  EXPECT_THROW(ops::resolve_smem_tile(d, 768, {64, 64, 8, 3, 4}), Error);     // TM does not divide BM
}

TEST_F(GemmVariantTest, SharedMemoryRefusesTilesOverTheDeviceLimit) {
  const auto& info = ctx().info();
  // 256 x 256 x 64: 131 KB of shared memory, more than any device's compute limit here.
  const ops::SmemTile huge{256, 256, 64, 8, 8};
  if ((64 * 257 + 64 * 256) * 4 <= int64_t(info.max_shared_memory)) GTEST_SKIP() << "device allows that much shared memory";
  ops::LinearOptions opt;
  opt.variant = ops::GemmVariant::SharedMemory;
  opt.smem = huge;
  try {
    record_small_linear(ctx(), opt);
    ADD_FAILURE() << "a tile over the shared-memory limit was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("shared memory"), std::string::npos) << e.what();
  }
}

}  // namespace

namespace {

}  // namespace

namespace {

// Every configuration the tuner may choose (runtime/ops/kernel_tuner.h) for
// odd row counts, packed f32 and f16 weights and the PyTorch layout, every epilogue.
TEST_F(GemmVariantTest, EveryTuningCandidateMatchesReference) {
  using V = ops::GemmVariant;
  const VariantCase cases[] = {
      // Each (case, configuration) is its own compiled pipeline (seconds of
      // JIT on lavapipe): few cases, together covering odd M, N, K, every
      // epilogue, f16 texels and the PyTorch layout.
      {V::Auto, 17, 130, 36, true, false, true, true, true},
      {V::Auto, 61, 127, 17, true, true, false},
      {V::Auto, 3, 200, 64, false, false, true, false},  // PyTorch layout
  };
  for (const auto& c : cases)
    for (const auto& cfg : ops::linear_candidates(ctx().info(), c.M, c.N)) {
      SCOPED_TRACE(cfg.str());
      const ops::LinearOptions forced = ops::with_linear_config({}, cfg);
      // The tuner may pick any candidate, so each must run here: one the
      // device cannot run is a failure, not a silent pass.
      if (auto why = ops::gemm_variant_unavailable(ctx().info(), forced.variant); !why.empty()) {
        ADD_FAILURE() << "tuning candidate the device cannot run: " << why;
        continue;
      }
      VariantCase v = c;
      v.variant = forced.variant;
      check_linear_case(ctx(), v, forced.variant, &forced);
    }
}

}  // namespace
