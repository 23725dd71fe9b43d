#include "runtime/ops/conv2d.h"

#include <algorithm>
#include <array>
#include <memory>

#include "runtime/ops/batch_split.h"
#include "runtime/ops/conv2d_shader.h"
#include "runtime/ops/kernel_tuner.h"
#include "runtime/ops/op_util.h"
#include "runtime/ops/param_format.h"

namespace r3::ops {

int64_t conv2d_output_size(int64_t n, int64_t k, int stride, int pad) {
  const int64_t span = n + 2 * int64_t(pad) - k;
  return span < 0 ? 0 : span / stride + 1;
}

namespace {

constexpr int64_t kCoutAlign = 16;  // packed output channels: a multiple of 16 (tiles clamp to it)

// Checks shapes and options (before anything is recorded); returns {Ho, Wo}.
std::array<int64_t, 2> check_conv2d(const DeviceTensor& x, int64_t wcout, int64_t wcin, int64_t wkh, int64_t wkw,
                                    const DeviceTensor* bias, const DeviceTensor& y, const Conv2dParams& prm) {
  const std::string op = "conv2d";
  require(x.shape.size() == 4, op, "input must be [B, Cin, H, W], got " + x.shape_str());
  const int64_t B = x.shape[0], Cin = x.shape[1], H = x.shape[2], W = x.shape[3];
  const int64_t Cout = wcout, KH = wkh, KW = wkw;
  const std::string wshape = "[" + std::to_string(Cout) + ", " + std::to_string(wcin) + ", " + std::to_string(KH) + ", " +
                             std::to_string(KW) + "]";
  require(wcin == Cin, op, "weight " + wshape + " does not take the " + std::to_string(Cin) + " channels of input " +
                                x.shape_str());
  require(KH >= 1 && KW >= 1 && KH <= 32 && KW <= 32, op, "kernel size " + wshape + " out of range 1..32");
  require(prm.stride >= 1 && prm.stride <= 16, op, "stride " + std::to_string(prm.stride) + " out of range 1..16");
  require(prm.pad >= 0 && prm.pad <= 32, op, "padding " + std::to_string(prm.pad) + " out of range 0..32");
  require(B >= 1 && Cin >= 1 && H >= 1 && W >= 1 && Cout >= 1, op, "empty tensor " + x.shape_str() + " / " + wshape);
  const int64_t Ho = conv2d_output_size(H, KH, prm.stride, prm.pad);
  const int64_t Wo = conv2d_output_size(W, KW, prm.stride, prm.pad);
  require(Ho >= 1 && Wo >= 1, op, "input " + x.shape_str() + " is smaller than the kernel " + wshape);
  const std::vector<int64_t> yshape{B, Cout, Ho, Wo};
  require(y.shape == yshape, op, "output " + y.shape_str() + " is not [" + std::to_string(B) + ", " + std::to_string(Cout) +
                                     ", " + std::to_string(Ho) + ", " + std::to_string(Wo) + "]");
  require(!bias || bias->numel() == Cout, op, "bias must have " + std::to_string(Cout) + " values");
  require(!prm.residual || prm.residual->shape == yshape, op, "residual must have the output's shape " + y.shape_str());
  require(!prm.residual2 || prm.residual2->shape == yshape, op, "residual2 must have the output's shape " + y.shape_str());
  require(!prm.residual2 || prm.residual, op, "residual2 without residual");
  require_float32(op, {&x, &y, prm.residual, prm.residual2}, "float32 activations");
  require(is_param_dtype(bias), op, "bias must be float32 or float16");
  require_int32_indexing(op, {x.numel(), y.numel()});

  return {Ho, Wo};
}

// The built-in register tile (output channels, pixels) where nothing is tuned.
std::pair<int, int> default_conv2d_tile(const DeviceInfo& info, int64_t Cout, int64_t KH, int64_t KW, int stride,
                                        int64_t Wo) {
  // CPU devices: 16 output channels by 16 pixels of a row (lavapipe keeps large
  // tiles in L1); other devices 8 x 8; 4 channels where Cout <= 4 (the head's
  // last conv). Other tiles win by 10-30% on some shapes in the sweeps
  // (docs/lavapipe_tuning.md), but within the noise of one machine and at the
  // price of more variants, each JIT-compiled for ~10 s the first time:
  // `regist3r tune` picks them per machine instead.
  const bool cpu = info.is_cpu();
  const int tco = Cout <= 4 ? 4 : cpu ? 16 : 8;
  // 1x1 convolutions reuse nothing across taps: 32 pixels per invocation halve
  // the weight loads per multiply-add.
  const int tp = cpu && KH == 1 && KW == 1 && stride == 1 && Cout > 4 && Wo >= 32 ? 32 : cpu ? 16 : 8;
  return {tco, tp};
}

}  // namespace

PackedConv2dWeight record_pack_conv2d_weight(CommandStream& cs, const DeviceTensor& w,
                                             const std::string& label) {
  Context& ctx = cs.context();
  const std::string op = "conv2d weight pack";
  require(w.shape.size() == 4 && w.numel() >= 1, op, "weight must be [Cout, Cin, kh, kw], got " + w.shape_str());
  require(is_param_dtype(w), op, "weights must be float32 or float16");
  require_int32_indexing(op, {w.numel()}, "weight " + w.shape_str());
  PackedConv2dWeight pw;
  pw.cout = w.shape[0], pw.cin = w.shape[1], pw.kh = w.shape[2], pw.kw = w.shape[3];
  const int64_t T = pw.kh * pw.kw, cin4 = (pw.cin + 3) / 4;
  const int64_t coutp = (pw.cout + kCoutAlign - 1) / kCoutAlign * kCoutAlign;
  const int64_t total = cin4 * T * coutp * 4;
  require_int32_indexing(op, {total}, "packed weight of " + w.shape_str());
  pw.packed = DeviceTensor::create(ctx, {cin4 * T, coutp, 4}, DType::F32, label);
  SpecConstants sc;
  sc.set(ConvWeightPackSpec::LocalSize, 64);
  const Kernel& k = ctx.kernels().get("conv_weight_pack", sc);
  const ConvWeightPackPush push{int32_t(pw.cout), int32_t(pw.cin), int32_t(T), int32_t(coutp), int32_t(total)};
  cs.dispatch(k, {bind(w, param_texel_format(w)), bind(pw.packed)}, push, linear_groups(ctx, total, 64),
              "conv2d weight pack " + w.shape_str());
  return pw;
}

void record_conv2d(CommandStream& cs, const DeviceTensor& x, const PackedConv2dWeight& w,
                   const DeviceTensor* bias, const DeviceTensor& y, const Conv2dParams& prm) {
  Context& ctx = cs.context();
  const std::string op = "conv2d";
  require(w.packed.valid() && w.packed.shape.size() == 3 && w.packed.shape[0] == (w.cin + 3) / 4 * w.kh * w.kw &&
              w.packed.shape[1] % kCoutAlign == 0 && w.packed.shape[1] >= w.cout && w.packed.shape[2] == 4 &&
              is_param_dtype(w.packed) && w.packed.offset % 16 == 0,
          op, "packed weight " + w.packed.shape_str() + " does not come from record_pack_conv2d_weight");
  require_int32_indexing(op, {w.packed.numel()}, "packed weight");
  const auto [Ho, Wo] = check_conv2d(x, w.cout, w.cin, w.kh, w.kw, bias, y, prm);
  if (needs_batch_split(ctx, x.shape[0], {&x, &y, prm.residual, prm.residual2})) {
    for (int64_t b = 0; b < x.shape[0]; ++b) {
      Conv2dParams item = prm;
      DeviceTensor r, r2;
      if (prm.residual) r = batch_item(*prm.residual, b), item.residual = &r;
      if (prm.residual2) r2 = batch_item(*prm.residual2, b), item.residual2 = &r2;
      record_conv2d(cs, batch_item(x, b), w, bias, batch_item(y, b), item);
    }
    return;
  }
  if (!prm.tile_co && !prm.tile_px) {
    auto record = [&](CommandStream& s, const DeviceTensor& xx, const DeviceTensor& yy, const Conv2dParams& p) {
      record_conv2d(s, xx, w, bias, yy, p);
    };
    if (auto c = tuned_config(ctx, conv2d_shape_class(x.shape, w, bias != nullptr, prm),
                              conv2d_candidates(ctx.info(), w.cout, w.kh, w.kw, prm.stride, y.shape[3]),
                              [&]() -> ConfigRecorder {
                                auto sx = std::make_shared<DeviceTensor>(tuning_scratch(ctx, x.shape, "tuning x"));
                                auto sy = std::make_shared<DeviceTensor>(
                                    DeviceTensor::create(ctx, y.shape, DType::F32, "tuning y"));
                                std::shared_ptr<DeviceTensor> sr, sr2;
                                if (prm.residual) sr = std::make_shared<DeviceTensor>(tuning_scratch(ctx, y.shape, "tuning residual"));
                                if (prm.residual2) sr2 = std::make_shared<DeviceTensor>(tuning_scratch(ctx, y.shape, "tuning residual2"));
                                return [=](CommandStream& s, const KernelConfig& c) {
                                  Conv2dParams p = with_conv2d_config(prm, c);
                                  p.residual = sr.get();
                                  p.residual2 = sr2.get();
                                  record(s, *sx, *sy, p);
                                };
                              })) {
      record(cs, x, y, with_conv2d_config(prm, *c));
      return;
    }
  }
  const int64_t B = x.shape[0], Cin = x.shape[1], H = x.shape[2], W = x.shape[3];
  const int64_t Cout = w.cout, KH = w.kh, KW = w.kw;

  // Register tile (output channels x pixels of a row): forced, tuned above, or
  // the built-in default. Few distinct tiles keep the number of compiled
  // variants (each JIT-compiled for about a second on lavapipe) small.
  auto [tco, tp] = default_conv2d_tile(ctx.info(), Cout, KH, KW, prm.stride, Wo);
  if (prm.tile_co) tco = prm.tile_co;
  if (prm.tile_px) tp = prm.tile_px;
  require(tco % 4 == 0 && tco >= 4 && tco <= 32 && tp % 4 == 0 && tp >= 4 && tp <= 64, op,
          "register tile " + std::to_string(tco) + " x " + std::to_string(tp) + " must be multiples of 4 up to 32 x 64");
  const bool vec_x = W % 4 == 0 && x.offset % 16 == 0;

  // Interleaved pixels across the lanes of a subgroup (1x1 only: wider kernels
  // need each lane's pixels contiguous to share the row segment across taps).
  // Measured ~10% faster for the 1x1 out_conv on lavapipe.
  const bool il = vec_x && KH == 1 && KW == 1 && prm.stride == 1 && prm.pad == 0;
  // RGBA output stores and residual loads (~5% on the 1x1 out_conv).
  const bool vec_y = Wo % 4 == 0 && y.offset % 16 == 0 && (!prm.residual || prm.residual->offset % 16 == 0) &&
                     (!prm.residual2 || prm.residual2->offset % 16 == 0);
  const VkFormat rfmt = vec_y ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT;
  SpecConstants sc;
  using S = Conv2dSpec;
  sc.set(S::LocalSize, 64).set(S::TileCout, tco).set(S::TilePixels, tp).set(S::KernelH, int32_t(KH))
      .set(S::KernelW, int32_t(KW)).set(S::Stride, prm.stride).set(S::Pad, prm.pad).set(S::Vec4Input, vec_x ? 1 : 0)
      .set(S::Interleave, il ? 1 : 0).set(S::Vec4Output, vec_y ? 1 : 0);
  const Kernel& k = ctx.kernels().get("conv2d", sc);
  Conv2dPush push{};

  push.B = int32_t(B), push.Cin = int32_t(Cin), push.H = int32_t(H), push.W = int32_t(W);
  push.Cout = int32_t(Cout), push.Ho = int32_t(Ho), push.Wo = int32_t(Wo);
  push.coutp = int32_t(w.packed.shape[1]);
  push.tiles_x = int32_t(il ? 8 * ceil_div(Wo, 8 * tp) : ceil_div(Wo, tp));
  push.co_blocks = int32_t(ceil_div(Cout, tco));
  const int64_t tiles = B * push.co_blocks * Ho * push.tiles_x;
  require_int32_indexing(op, {tiles}, "tile count");

  push.tiles = int32_t(tiles);
  push.relu = prm.relu_input ? 1 : 0;
  push.has_bias = bias ? 1 : 0;
  push.has_residual = prm.residual ? 1 : 0;
  push.has_residual2 = prm.residual2 ? 1 : 0;
  cs.dispatch(k,
              {bind(x, vec_x ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT), bind(w.packed, param_texel_format(w.packed, true)),
               bind_optional(ctx, bias, param_texel_format(bias)), bind_optional(ctx, prm.residual, rfmt), bind(y),
               bind_optional(ctx, prm.residual2, rfmt), bind_optional(ctx, vec_y ? &y : nullptr, VK_FORMAT_R32G32B32A32_SFLOAT)},
              push, linear_groups(ctx, tiles, 64),
              "conv2d " + std::to_string(Cin) + "->" + std::to_string(Cout) + " k" + std::to_string(KH) + "x" +
                  std::to_string(KW) + " s" + std::to_string(prm.stride) + " " + std::to_string(Ho) + "x" +
                  std::to_string(Wo) + " [tco=" + std::to_string(tco) + " tpx=" + std::to_string(tp) + "]");
}

std::string conv2d_shape_class(const std::vector<int64_t>& xshape, const PackedConv2dWeight& w, bool bias,
                               const Conv2dParams& p) {
  std::string s = "conv2d x=";
  for (size_t i = 0; i < xshape.size(); ++i) s += (i ? "x" : "") + std::to_string(xshape[i]);
  return s + " cout=" + std::to_string(w.cout) + " k=" + std::to_string(w.kh) + "x" + std::to_string(w.kw) +
         " s=" + std::to_string(p.stride) + " p=" + std::to_string(p.pad) + (p.relu_input ? " relu" : "") +
         (bias ? " bias" : "") + (p.residual ? " residual" : "") + (p.residual2 ? " residual2" : "");
}

std::vector<KernelConfig> conv2d_candidates(const DeviceInfo& info, int64_t cout, int64_t kh, int64_t kw, int stride,
                                            int64_t wo) {
  auto cfg = [](int co, int px) { return KernelConfig().set("tco", co).set("tpx", px); };
  std::vector<KernelConfig> out;
  auto add = [&](KernelConfig c) {
    if (std::find(out.begin(), out.end(), c) == out.end()) out.push_back(std::move(c));
  };
  const auto [dco, dpx] = default_conv2d_tile(info, cout, kh, kw, stride, wo);
  add(cfg(dco, dpx));  // the built-in default first
  const bool cpu = info.is_cpu();
  if (cout <= 4) {
    // The head's last 1x1 conv: 4 channels per invocation, the pixels vary.
    for (int px : {32, 8, 16}) add(cfg(4, px));
    return out;
  }
  if (cpu) {
    for (auto [co, px] : {std::pair{16, 16}, {16, 32}, {32, 16}, {16, 8}, {8, 32}, {8, 16}}) add(cfg(co, px));
  } else {
    for (auto [co, px] : {std::pair{8, 8}, {16, 8}, {8, 16}, {16, 16}, {4, 8}, {8, 4}}) add(cfg(co, px));
  }
  return out;
}

Conv2dParams with_conv2d_config(Conv2dParams p, const KernelConfig& c) {
  p.tile_co = c.get("tco", 0);
  p.tile_px = c.get("tpx", 0);
  return p;
}

void record_conv2d(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& w,
                   const DeviceTensor* bias, const DeviceTensor& y, const Conv2dParams& prm) {
  require(w.shape.size() == 4, "conv2d",
 "weight must be [Cout, Cin, kh, kw], got " + w.shape_str());
  require(is_param_dtype(w), "conv2d", "weights must be float32 or float16");
  check_conv2d(x, w.shape[0], w.shape[1], w.shape[2], w.shape[3], bias, y, prm);
  record_conv2d(cs, x, record_pack_conv2d_weight(cs, w), bias, y, prm);
}

}  // namespace r3::ops
