#include "runtime/ops/linear.h"

#include <algorithm>
#include <cstdlib>
#include <memory>
#include <optional>

#include "core/error.h"
#include "runtime/ops/kernel_tuner.h"
#include "runtime/ops/linear_shader.h"
#include "runtime/ops/op_util.h"
#include "runtime/ops/param_format.h"

namespace r3::ops {

PackedLinearWeight upload_packed_linear_weight(Context& ctx, std::span<const float> w, int64_t N, int64_t K,
                                               const std::string& label, DType storage) {
  require(storage == DType::F32 || storage == DType::F16, "linear weight upload", "storage must be F32 or F16");
  PackedLinearWeight pw;
  pw.n = N, pw.k = K;
  auto packed = pack_linear_weight(w, N, K);
  pw.packed = DeviceTensor::create(ctx, {(K + 3) / 4, linear_packed_columns(N), 4}, storage, label);
  if (storage == DType::F32) {
    pw.packed.upload(packed);
  } else {
    std::vector<uint16_t> h(packed.size());
    floats_to_halves(packed.data(), h.data(), h.size());
    pw.packed.upload_bytes(h.data(), h.size() * 2);
  }
  return pw;
}

PackedLinearWeight record_pack_linear_weight(CommandStream& cs, const DeviceTensor& w,
                                             const std::string& label) {
  Context& ctx = cs.context();
  const std::string op = "linear weight pack";
  require(w.shape.size() == 2 && w.numel() >= 1, op, "weight must be [N, K], got " + w.shape_str());
  require(is_param_dtype(w), op, "weights must be float32 or float16");
  PackedLinearWeight pw;
  pw.n = w.shape[0], pw.k = w.shape[1];
  const int64_t total = linear_packed_size(pw.n, pw.k);
  require_int32_indexing(op, {total}, "packed weight of " + w.shape_str());
  pw.packed = DeviceTensor::create(ctx, {(pw.k + 3) / 4, linear_packed_columns(pw.n), 4}, DType::F32, label);
  SpecConstants sc;
  sc.set(LinearWeightPackSpec::LocalSize, 64);
  const Kernel& k = ctx.kernels().get("linear_weight_pack", sc);
  const LinearWeightPackPush push{int32_t(pw.n), int32_t(pw.k), int32_t(linear_packed_columns(pw.n)), int32_t(total)};
  cs.dispatch(k, {bind(w, param_texel_format(w)), bind(pw.packed)}, push, linear_groups(ctx, total, 64),
              "linear weight pack " + w.shape_str());
  return pw;
}

const char* gemm_variant_name(GemmVariant v) {
  switch (v) {
    case GemmVariant::Auto: return "auto";
    case GemmVariant::CpuTiled: return "cpu-tiled";
    case GemmVariant::SharedMemory: return "smem";
    case GemmVariant::CoopMatrix: return "coopmat";
  }
  return "?";
}

GemmVariant parse_gemm_variant(const std::string& name) {
  for (GemmVariant v : {GemmVariant::Auto, GemmVariant::CpuTiled, GemmVariant::SharedMemory, GemmVariant::CoopMatrix})
    if (name == gemm_variant_name(v)) return v;
  throw Error("unknown GEMM variant '" + name + "' (auto, cpu-tiled, smem, coopmat)");
}

namespace {

// The cooperative-matrix shader (shaders/gemm_coopmat.comp) is not part of this
// build: glslc from shaderc 2023.2 / glslang 12 has no GL_KHR_cooperative_matrix.
bool coopmat_shader_built() { return !embedded_shader("gemm_coopmat").empty(); }

// Shared memory of gemm_smem.comp for a tile (xs is padded to BM + 1 columns).
int64_t smem_bytes(const SmemTile& t) { return (int64_t(t.bk) * (t.bm + 1) + int64_t(t.bk) * t.bn) * 4; }

}  // namespace

std::string gemm_variant_unavailable(const DeviceInfo& info, GemmVariant v) {
  switch (v) {
    case GemmVariant::Auto:
    case GemmVariant::CpuTiled: return "";
    case GemmVariant::SharedMemory: {
      const SmemTile smallest{16, 16, 4, 2, 2};  // 64 invocations
      if (info.max_workgroup_invocations < 64 || info.max_workgroup_size[0] < 64)
        return "device allows fewer than 64 invocations per workgroup";
      if (smem_bytes(smallest) > int64_t(info.max_shared_memory))
        return "device has only " + std::to_string(info.max_shared_memory) + " bytes of shared memory";
      return "";
    }
    case GemmVariant::CoopMatrix: {
      std::string why;
      if (!info.cooperative_matrix) why = "device lacks VK_KHR_cooperative_matrix";
      else if (!info.cooperative_matrix_f16_f32)
        why = "device's VK_KHR_cooperative_matrix has no fp16 x fp16 -> fp32 subgroup shape";
      if (!coopmat_shader_built())
        why += std::string(why.empty() ? "" : "; ") +
               "this build has no cooperative-matrix shader (its glslc cannot compile GL_KHR_cooperative_matrix)";
      return why;
    }
  }
  return "unknown variant";
}

GemmVariant resolve_gemm_variant(const DeviceInfo& info, const LinearOptions& opt) {
  if (opt.variant != GemmVariant::Auto) return opt.variant;
  if (opt.tile_m || opt.tile_n || opt.interleave >= 0) return GemmVariant::CpuTiled;
  return info.is_cpu() || info.is_llvmpipe() ? GemmVariant::CpuTiled : GemmVariant::SharedMemory;
}

SmemTile resolve_smem_tile(const DeviceInfo& info, int64_t M, const SmemTile& req) {
  SmemTile t;
  // Defaults: 64 x 64 blocks (32 rows for short inputs), BK 16, 4 x 4 per
  // invocation (256 invocations, 8.3 KiB of shared memory).
  t.bm = req.bm ? req.bm : M <= 32 ? 32 : 64;
  t.bn = req.bn ? req.bn : 64;
  t.bk = req.bk ? req.bk : 16;
  t.tm = req.tm ? req.tm : std::clamp(t.bm / 16, 1, 8);
  t.tn = req.tn ? req.tn : std::clamp(t.bn / 16, 1, 8);
  const auto invocations = [&] { return int64_t(t.bm / std::max(t.tm, 1)) * (t.bn / std::max(t.tn, 1)); };
  const int64_t max_inv = std::min<int64_t>(info.max_workgroup_invocations, info.max_workgroup_size[0]);
  // Fit the defaults to small devices: larger sub-tiles, then a shorter K step.
  while (invocations() > max_inv && !req.tm && t.tm < 8 && t.bm % (2 * t.tm) == 0) t.tm *= 2;
  while (invocations() > max_inv && !req.tn && t.tn < 8 && t.bn % (2 * t.tn) == 0) t.tn *= 2;
  while (smem_bytes(t) > int64_t(info.max_shared_memory) && !req.bk && t.bk > 4) t.bk /= 2;
  const std::string op = "linear (shared-memory variant)";
  const std::string tile = "tile " + std::to_string(t.bm) + "x" + std::to_string(t.bn) + "x" + std::to_string(t.bk) +
                           " with " + std::to_string(t.tm) + "x" + std::to_string(t.tn) + " per invocation";
  require(t.bm >= 1 && t.bm <= 256 && t.bn >= 1 && t.bn <= 256, op, tile + ": BM and BN must be 1..256");
  require(t.bk >= 4 && t.bk <= 64 && t.bk % 4 == 0, op, tile + ": BK must be a multiple of 4 in 4..64");
  require(t.tm >= 1 && t.tm <= 8 && t.tn >= 1 && t.tn <= 8 && t.bm % t.tm == 0 && t.bn % t.tn == 0, op,
          tile + ": TM, TN must be 1..8 and divide BM, BN");
  require(invocations() <= max_inv, op,
          tile + ": " + std::to_string(invocations()) + " invocations per workgroup, the device allows " +
              std::to_string(max_inv));
  require(smem_bytes(t) <= int64_t(info.max_shared_memory), op,
          tile + ": needs " + std::to_string(smem_bytes(t)) + " bytes of shared memory, the device allows " +
              std::to_string(info.max_shared_memory));
  return t;
}

namespace {

// Validates x, y and the options against N, K; returns M.
int64_t check_linear(const DeviceTensor& x, int64_t N, int64_t K, const DeviceTensor& y, const LinearOptions& opt) {
  const std::string op = "linear";
  require(!x.shape.empty() && x.shape.back() == K, op, "input " + x.shape_str() + " does not end in K=" + std::to_string(K));
  const int64_t M = x.numel() / K;
  require(M >= 1, op, "empty input " + x.shape_str());
  require(y.numel() == M * N && y.shape.back() == N, op,
          "output " + y.shape_str() + " is not [" + std::to_string(M) + ", " + std::to_string(N) + "]");
  require(!opt.bias || opt.bias->numel() == N, op, "bias must have " + std::to_string(N) + " values");
  require(!opt.residual || opt.residual->numel() == M * N, op, "residual must be [M, N]");
  require_float32(op, {&x, &y, pointer_or_null(opt.residual)}, "float32 activations");
  require(is_param_dtype(pointer_or_null(opt.bias)), op, "bias must be float32 or float16");
  require_int32_indexing(op, {M * K, M * N});
  require(opt.tile_m >= 0 && opt.tile_m <= 32 && (opt.tile_n == 0 || opt.tile_n == 4 || opt.tile_n == 8 || opt.tile_n == 16),
          op, "register tile " + std::to_string(opt.tile_m) + " x " + std::to_string(opt.tile_n) +
                  " must be up to 32 rows by 4, 8 or 16 columns");
  return M;
}

// Rows per invocation on CPU devices: the candidate with the least estimated
// cost, padded rows * (1 + 2/TM) (the second term: X/W fetches per
// multiply-add), so 196 tokens get 28 (exact) and 768 get 24. Measured on
// lavapipe (packed, 16 columns): 24 and 28 rows ~5-10% faster than 16, 8 rows
// ~25% slower.
int pick_tile_m(int64_t M) {
  int best = 16;
  double best_cost = 1e300;
  for (int t : {28, 24, 16, 14, 12, 8, 4}) {
    const double cost = double((M + t - 1) / t * t) * (1.0 + 2.0 / t);
    if (cost < best_cost - 1e-9) best = t, best_cost = cost;
  }
  return best;
}

// Mesa's major version from the driver info ("Mesa 25.0.7 (LLVM 15.0.6)"; lavapipe
// reports driverVersion 1), 0 when it is not there.
int mesa_major_version(const DeviceInfo& info) {
  const auto at = info.driver_info.find("Mesa ");
  return at == std::string::npos ? 0 : std::atoi(info.driver_info.c_str() + at + 5);
}

// The tiled kernel; w_packed selects the W layout (wn: its texel columns).
void record_tiled(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& wt, bool w_packed,
                  int64_t wn, int64_t M, int64_t N, int64_t K, const DeviceTensor& y, const LinearOptions& opt) {
  Context& ctx = cs.context();
  const bool cpu = ctx.info().is_cpu();
  int tm = opt.tile_m ? opt.tile_m : cpu ? pick_tile_m(M) : 8;
  int tn = opt.tile_n ? opt.tile_n : cpu ? (N <= 4 ? 4 : N <= 8 ? 8 : 16) : 8;
  const bool vec_x = K % 4 == 0 && x.offset % 16 == 0;
  // Measured on lavapipe: interleaved columns ~1.7-2.2x faster with the packed
  // layout, slower with the PyTorch layout (whose rows are K floats apart anyway).
  // Groups of 4 columns per lane (2) run the main loop as fast as single
  // columns (1) and let the epilogue store RGBA texels.
  const int interleave = opt.interleave >= 0 ? opt.interleave : w_packed && N >= 8 * tn ? (tn % 4 == 0 ? 2 : 1) : 0;
  require(interleave >= 0 && interleave <= 2 && (interleave != 2 || tn % 4 == 0), "linear",
          "column order il=" + std::to_string(interleave) + " with " + std::to_string(tn) +
              " columns per invocation (il is 0, 1 or 2; 2 needs a multiple of 4 columns)");
  const auto aligned = [](const std::optional<DeviceTensor>& t) { return !t || t->offset % 16 == 0; };
  const bool vec_y = interleave != 1 && tn % 4 == 0 && N % 4 == 0 && y.offset % 16 == 0 && aligned(opt.bias) &&
                     aligned(opt.residual);
  const bool mesa22_lavapipe = ctx.info().is_llvmpipe() && mesa_major_version(ctx.info()) < 23;
  const bool unroll_act = opt.unroll_activation >= 0 ? opt.unroll_activation == 1 : !mesa22_lavapipe;
  const int64_t tiles_n = interleave ? ceil_div(N, 8 * tn) : ceil_div(N, tn);
  const int64_t tiles = int64_t(ceil_div(M, tm)) * tiles_n * (interleave ? 8 : 1);
  require_int32_indexing("linear", {tiles}, "tile count");
  // Groups of 64 (a multiple of the subgroup size 8 that the interleaved order
  // assumes); groups of 16 for small dispatches measured no better on lavapipe.
  const int local = 64;
  SpecConstants sc;
  using S = GemmTiledSpec;
  sc.set(S::LocalSize, local).set(S::TileM, tm).set(S::TileN, tn).set(S::Vec4Input, vec_x ? 1 : 0)
      .set(S::PackedWeight, w_packed ? 1 : 0).set(S::Interleave, interleave)
      .set(S::Activation, opt.activation == Activation::Gelu ? 1 : 0).set(S::Vec4Output, vec_y ? 1 : 0)
      .set(S::UnrollActivation, unroll_act ? 1 : 0);
  const Kernel& k = ctx.kernels().get("gemm_tiled", sc);
  const GemmTiledPush push{int32_t(M),     int32_t(N),  int32_t(K),       int32_t(tiles_n),
                           int32_t(tiles), int32_t(wn), opt.bias ? 1 : 0, opt.residual ? 1 : 0};
  cs.dispatch(k,
              {bind(x, vec_x ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT), bind(wt, param_texel_format(wt, true)),
               bind_optional(ctx, opt.bias, opt.bias ? param_texel_format(*opt.bias, vec_y) : VK_FORMAT_R32_SFLOAT),
               bind_optional(ctx, opt.residual, vec_y ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT), bind(y)},
              push, linear_groups(ctx, tiles, uint32_t(local)),
              std::string(w_packed ? "linear(packed) " : "linear ") + std::to_string(M) + "x" + std::to_string(N) + "x" +
                  std::to_string(K) + " [tm=" + std::to_string(tm) + " tn=" + std::to_string(tn) +
                  " il=" + std::to_string(interleave) + "]");
}

// The shared-memory kernel; w_packed selects the W layout (wn: its texel columns).
void record_smem(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& wt, bool w_packed,
                 int64_t wn, int64_t M, int64_t N, int64_t K, const DeviceTensor& y, const LinearOptions& opt) {
  Context& ctx = cs.context();
  if (auto why = gemm_variant_unavailable(ctx.info(), GemmVariant::SharedMemory); !why.empty())
    throw Error("linear: the shared-memory variant cannot run: " + why);
  const SmemTile t = resolve_smem_tile(ctx.info(), M, opt.smem);
  const bool vec_x = K % 4 == 0 && x.offset % 16 == 0;
  SpecConstants sc;
  using S = GemmSmemSpec;
  sc.set(S::LocalSize, (t.bm / t.tm) * (t.bn / t.tn)).set(S::BlockM, t.bm).set(S::BlockN, t.bn).set(S::BlockK, t.bk)
      .set(S::TileM, t.tm).set(S::TileN, t.tn).set(S::Vec4Input, vec_x ? 1 : 0).set(S::PackedWeight, w_packed ? 1 : 0)
      .set(S::Activation, opt.activation == Activation::Gelu ? 1 : 0);
  const Kernel& k = ctx.kernels().get("gemm_smem", sc);
  const GemmSmemPush push{int32_t(M), int32_t(N), int32_t(K), int32_t(wn), opt.bias ? 1 : 0, opt.residual ? 1 : 0};
  const VkFormat w_format = w_packed ? param_texel_format(wt, true) : VK_FORMAT_R32_SFLOAT;
  cs.dispatch(k,
              {bind(x, vec_x ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT), bind(wt, w_format),
               bind_optional(ctx, opt.bias, param_texel_format(pointer_or_null(opt.bias))), bind_optional(ctx, opt.residual), bind(y)},
              push, {ceil_div(N, t.bn), ceil_div(M, t.bm), 1},
              std::string(w_packed ? "linear(packed, smem) " : "linear(smem) ") + std::to_string(M) + "x" +
                  std::to_string(N) + "x" + std::to_string(K) + " [bm=" + std::to_string(t.bm) + " bn=" +
                  std::to_string(t.bn) + " bk=" + std::to_string(t.bk) + " tm=" + std::to_string(t.tm) + " tn=" +
                  std::to_string(t.tn) + "]");
}

void refuse_coopmat(const Context& ctx) {
  auto why = gemm_variant_unavailable(ctx.info(), GemmVariant::CoopMatrix);
  throw Error("linear: the cooperative-matrix variant cannot run: " + (why.empty() ? std::string("not implemented") : why));
}

}  // namespace

namespace {

void record_linear_torch(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& w,
                         const DeviceTensor& y, const LinearOptions& opt) {
  Context& ctx = cs.context();
  const std::string op = "linear";
  require(w.shape.size() == 2, op, "weight must be [N, K], got " + w.shape_str());
  const int64_t N = w.shape[0], K = w.shape[1];
  const int64_t M = check_linear(x, N, K, y, opt);
  require_float32(op, {&w}, "float32 weight (pack float16 weights)");
  require_int32_indexing(op, {N * K}, "weight");
  switch (resolve_gemm_variant(ctx.info(), opt)) {
    case GemmVariant::SharedMemory: record_smem(cs, x, w, false, N, M, N, K, y, opt); return;
    case GemmVariant::CoopMatrix: refuse_coopmat(ctx); return;
    default: break;
  }
  // PyTorch layout read as RGBA texels by the tiled kernel (~30% slower than packed).
  if (K % 4 == 0 && x.offset % 16 == 0 && w.offset % 16 == 0 && (opt.tile_n == 0 || opt.tile_n % 4 == 0)) {
    record_tiled(cs, x, w, false, N, M, N, K, y, opt);
    return;
  }
  // Fallback: small tiles, R32F loads.
  const int tm = opt.tile_m ? opt.tile_m : 4, tn = opt.tile_n ? opt.tile_n : 4;
  SpecConstants sc;
  sc.set(GemmSpec::LocalSize, 64).set(GemmSpec::TileM, tm).set(GemmSpec::TileN, tn).set(GemmSpec::Vec4, 0)
      .set(GemmSpec::HasBias, opt.bias ? 1 : 0).set(GemmSpec::Activation, opt.activation == Activation::Gelu ? 1 : 0)
      .set(GemmSpec::HasResidual, opt.residual ? 1 : 0);
  const Kernel& k = ctx.kernels().get("gemm", sc);
  const GemmPush push{int32_t(M), int32_t(N), int32_t(K), int32_t(ceil_div(N, tn))};

  const int64_t tiles = int64_t(ceil_div(M, tm)) * push.tiles_n;
  cs.dispatch(k,
              {bind(x, VK_FORMAT_R32_SFLOAT), bind(w, VK_FORMAT_R32_SFLOAT),
               bind_optional(ctx, opt.bias, param_texel_format(pointer_or_null(opt.bias))), bind_optional(ctx, opt.residual), bind(y)},
              push, linear_groups(ctx, tiles, 64), "linear " + std::to_string(M) + "x" + std::to_string(N) + "x" + std::to_string(K));
}

void record_linear_packed(CommandStream& cs, const DeviceTensor& x, const PackedLinearWeight& w,
                          const DeviceTensor& y, const LinearOptions& opt) {
  Context& ctx = cs.context();
  const std::string op = "linear";
  require(w.packed.valid() && w.n >= 1 && w.k >= 1 && w.packed.numel() == linear_packed_size(w.n, w.k), op,
          "packed weight " + w.packed.shape_str() + " is not the packed layout of [" + std::to_string(w.n) + ", " +
              std::to_string(w.k) + "]");
  require(is_param_dtype(w.packed), op, "packed weight must be float32 or float16");
  require(w.packed.offset % 16 == 0, op, "packed weight must start 16-byte aligned");
  require_int32_indexing(op, {w.packed.numel()}, "packed weight");

  const int64_t M = check_linear(x, w.n, w.k, y, opt);
  switch (resolve_gemm_variant(ctx.info(), opt)) {
    case GemmVariant::SharedMemory:
      record_smem(cs, x, w.packed, true, linear_packed_columns(w.n), M, w.n, w.k, y, opt);
      return;
    case GemmVariant::CoopMatrix: refuse_coopmat(ctx); return;
    default: break;
  }
  record_tiled(cs, x, w.packed, true, linear_packed_columns(w.n), M, w.n, w.k, y, opt);
}

// Options with nothing forced: the op may take its configuration from the tuning table.
bool tunable(const LinearOptions& o) {
  return o.variant == GemmVariant::Auto && !o.tile_m && !o.tile_n && o.interleave < 0 && !o.smem.bm && !o.smem.bn &&
         !o.smem.bk && !o.smem.tm && !o.smem.tn;
}

// The tuned configuration for this call, if any (measured here on first use).
std::optional<KernelConfig> linear_tuned(Context& ctx, const DeviceTensor& x, int64_t N, int64_t K, DType wtype,
                                         bool packed, const DeviceTensor& y, const LinearOptions& opt,
                                         const std::function<void(CommandStream&, const DeviceTensor&, const DeviceTensor&,
                                                                  const LinearOptions&)>& record) {
  if (!tunable(opt)) return std::nullopt;
  const int64_t M = x.numel() / K;
  return tuned_config(ctx, linear_shape_class(M, N, K, wtype, packed, opt), linear_candidates(ctx.info(), M, N),
                      [&]() -> ConfigRecorder {
                        auto sx = std::make_shared<DeviceTensor>(tuning_scratch(ctx, {M, K}, "tuning x"));
                        auto sy = std::make_shared<DeviceTensor>(DeviceTensor::create(ctx, {M, N}, DType::F32, "tuning y"));
                        std::shared_ptr<DeviceTensor> sr;
                        if (opt.residual) sr = std::make_shared<DeviceTensor>(tuning_scratch(ctx, {M, N}, "tuning residual"));
                        return [=, &ctx](CommandStream& cs, const KernelConfig& c) {
                          LinearOptions o = with_linear_config(opt, c);
                          if (sr) o.residual = *sr;
                          record(cs, *sx, *sy, o);
                        };
                      });
}

}  // namespace

std::string linear_shape_class(int64_t M, int64_t N, int64_t K, DType weight, bool packed, const LinearOptions& opt) {
  return "linear M=" + std::to_string(M) + " N=" + std::to_string(N) + " K=" + std::to_string(K) + " w=" +
         dtype_name(weight) + (packed ? " packed" : " torch") + (opt.activation == Activation::Gelu ? " gelu" : "") +
         (opt.residual ? " residual" : "");
}

std::vector<KernelConfig> linear_candidates(const DeviceInfo& info, int64_t M, int64_t N) {
  std::vector<KernelConfig> out;
  auto add = [&](KernelConfig c) {
    if (std::find(out.begin(), out.end(), c) == out.end()) out.push_back(std::move(c));
  };
  auto tiled = [](int tm, int tn, int il) { return KernelConfig().set("variant", 0).set("tm", tm).set("tn", tn).set("il", il); };
  auto smem = [](int bm, int bn, int bk, int tm, int tn) {
    return KernelConfig().set("variant", 1).set("bm", bm).set("bn", bn).set("bk", bk).set("tm", tm).set("tn", tn);
  };
  if (resolve_gemm_variant(info, {}) == GemmVariant::CpuTiled) {
    // The default first (tuning never picks a slower one than noise allows),
    // then other register tiles and the column orders.
    // Column order by shape, as record_tiled picks it: interleaved groups of 4
    // where a subgroup's block fits, else adjacent columns.
    const int tm = pick_tile_m(M), tn = N <= 4 ? 4 : N <= 8 ? 8 : 16;
    const auto il = [N](int cols) { return N >= 8 * cols ? 2 : 0; };
    add(tiled(tm, tn, il(tn)));
    for (int m : {16, 8, 12, 32}) add(tiled(m, tn, il(tn)));
    if (tn == 16) {
      // Narrower column tiles: Mesa 25's lavapipe runs 8 columns ~25% faster
      // than 16 (4 columns measured slower again).
      add(tiled(tm, 8, il(8)));
      add(tiled(32, 8, il(8)));
    }
    // The other column orders: single interleaved columns (scalar epilogue) and adjacent ones.
    if (N >= 8 * tn) add(tiled(tm, tn, 1));
    add(tiled(tm, tn, N >= 8 * tn ? 0 : 2));
  } else {
    const SmemTile d = resolve_smem_tile(info, M, {});
    add(smem(d.bm, d.bn, d.bk, d.tm, d.tn));
    for (SmemTile t : {SmemTile{64, 64, 16, 4, 4}, SmemTile{128, 64, 16, 8, 4}, SmemTile{64, 128, 16, 4, 8},
                       SmemTile{128, 128, 16, 8, 8}, SmemTile{32, 64, 16, 2, 4}, SmemTile{64, 64, 32, 4, 4}})
      add(smem(t.bm, t.bn, t.bk, t.tm, t.tn));
    add(tiled(8, 8, 0));
  }
  return out;
}

LinearOptions with_linear_config(LinearOptions opt, const KernelConfig& c) {
  if (c.get("variant", 0) == 1) {
    opt.variant = GemmVariant::SharedMemory;
    opt.smem = SmemTile{c.get("bm", 0), c.get("bn", 0), c.get("bk", 0), c.get("tm", 0), c.get("tn", 0)};
  } else {
    opt.variant = GemmVariant::CpuTiled;
    opt.tile_m = c.get("tm", 0);
    opt.tile_n = c.get("tn", 0);
    opt.interleave = c.get("il", -1);
  }
  return opt;
}

void record_linear(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& w,
                   const DeviceTensor& y, const LinearOptions& opt) {
  Context& ctx = cs.context();
  require(w.shape.size() == 2, "linear", "weight must be [N, K], got " + w.shape_str());
  check_linear(x, w.shape[0], w.shape[1], y, opt);
  auto rec = [&](CommandStream& s, const DeviceTensor& xx, const DeviceTensor& yy, const LinearOptions& o) {
    record_linear_torch(s, xx, w, yy, o);
  };
  // The PyTorch layout's fallback kernel (odd K, unaligned) has no tiles to tune.
  const bool tiled_path = w.shape[1] % 4 == 0 && x.offset % 16 == 0 && w.offset % 16 == 0;
  if (auto c = tiled_path ? linear_tuned(ctx, x, w.shape[0], w.shape[1], w.dtype, false, y, opt, rec) : std::nullopt)
    record_linear_torch(cs, x, w, y, with_linear_config(opt, *c));
  else
    record_linear_torch(cs, x, w, y, opt);
}

void record_linear(CommandStream& cs, const DeviceTensor& x, const PackedLinearWeight& w,
                   const DeviceTensor& y, const LinearOptions& opt) {
  Context& ctx = cs.context();
  check_linear(x, w.n, w.k, y, opt);
  auto rec = [&](CommandStream& s, const DeviceTensor& xx, const DeviceTensor& yy, const LinearOptions& o) {
    record_linear_packed(s, xx, w, yy, o);
  };
  if (auto c = linear_tuned(ctx, x, w.n, w.k, w.packed.dtype, true, y, opt, rec))
    record_linear_packed(cs, x, w, y, with_linear_config(opt, *c));
  else
    record_linear_packed(cs, x, w, y, opt);
}

}  // namespace r3::ops
