#include "model/heads.h"

#include "runtime/ops/conv2d.h"
#include "runtime/ops/conv_transpose.h"
#include "runtime/ops/elementwise.h"
#include "runtime/ops/linear.h"
#include "runtime/ops/pixel_shuffle.h"
#include "runtime/ops/crop.h"
#include "runtime/ops/upsample_bilinear.h"
#include "runtime/ops/tokens_to_nchw.h"

namespace r3 {
namespace {

using KeyList = std::vector<std::pair<std::string, std::vector<int64_t>>>;

void conv_keys(KeyList& k, const std::string& p, int64_t out, int64_t in, int64_t ks, bool bias = true) {
  k.push_back({p + "weight", {out, in, ks, ks}});
  if (bias) k.push_back({p + "bias", {out}});
}

// Official DPT fusion block names: refinenet{4,3,2,1} consume layer {4,3,2,1}.
std::string refinenet(const std::string& prefix, int level) {
  return prefix + "dpt.scratch.refinenet" + std::to_string(level) + ".";
}

}  // namespace

KeyList head_weight_keys(const std::string& prefix, const NetworkConfig& cfg) {
  KeyList k;
  if (cfg.head == HeadKind::Linear) {
    const int64_t out = 4 * int64_t(cfg.patch_size) * cfg.patch_size;
    k.push_back({prefix + "proj.weight", {out, cfg.dec_dim}});
    k.push_back({prefix + "proj.bias", {out}});
    return k;
  }
  const std::string d = prefix + "dpt.";
  const auto& L = cfg.dpt_layer_dims;
  const int64_t F = cfg.dpt_feature_dim;
  const int64_t tok[4] = {cfg.enc_dim, cfg.dec_dim, cfg.dec_dim, cfg.dec_dim};
  for (int i = 0; i < 4; ++i) conv_keys(k, d + "act_postprocess." + std::to_string(i) + ".0.", L[i], tok[i], 1);
  k.push_back({d + "act_postprocess.0.1.weight", {L[0], L[0], 4, 4}});  // ConvTranspose: [in, out, k, k]
  k.push_back({d + "act_postprocess.0.1.bias", {L[0]}});
  k.push_back({d + "act_postprocess.1.1.weight", {L[1], L[1], 2, 2}});
  k.push_back({d + "act_postprocess.1.1.bias", {L[1]}});
  conv_keys(k, d + "act_postprocess.3.1.", L[3], L[3], 3);
  for (int i = 0; i < 4; ++i)
    conv_keys(k, d + "scratch.layer" + std::to_string(i + 1) + "_rn.", F, L[i], 3, /*bias=*/false);
  for (int level = 1; level <= 4; ++level) {
    const std::string r = refinenet(prefix, level);
    conv_keys(k, r + "out_conv.", F, F, 1);
    for (int u = 1; u <= 2; ++u)
      for (int c = 1; c <= 2; ++c)
        conv_keys(k, r + "resConfUnit" + std::to_string(u) + ".conv" + std::to_string(c) + ".", F, F, 3);
  }
  conv_keys(k, d + "head.0.", cfg.dpt_head_mid_dim, F, 3);
  conv_keys(k, d + "head.2.", cfg.dpt_last_dim, cfg.dpt_head_mid_dim, 3);
  conv_keys(k, d + "head.4.", 4, cfg.dpt_last_dim, 1);
  return k;
}

namespace {

struct DptContext {
  CommandStream& cs;
  Context& ctx;
  Workspace& ws;
  const DeviceWeights& w;
  int64_t B;

  void conv(const std::string& p, const DeviceTensor& x, const DeviceTensor& y, int stride, int pad,
            bool relu_input = false, const DeviceTensor* residual = nullptr, bool bias = true) {
    ops::Conv2dParams cp;
    cp.stride = stride;
    cp.pad = pad;
    cp.relu_input = relu_input;
    cp.residual = residual;
    const auto& packed = ws.packed_conv(cs, p + "weight", w.get(p + "weight"));
    ops::record_conv2d(cs, x, packed, bias ? &w.get(p + "bias") : nullptr, y, cp);
  }
  DeviceTensor tensor(const std::string& slot, int64_t c, int64_t h, int64_t wd) {
    return ws.get(slot, {B, c, h, wd});
  }
  // ResidualConvUnit (pre-activation): x + conv2(relu(conv1(relu(x)))).
  void rcu(const std::string& p, const DeviceTensor& x, const DeviceTensor& out, const std::string& tmp) {
    auto t = tensor(tmp, x.shape[1], x.shape[2], x.shape[3]);
    conv(p + "conv1.", x, t, 1, 1, /*relu_input=*/true);
    conv(p + "conv2.", t, out, 1, 1, /*relu_input=*/true, &x);
  }
  // FeatureFusionBlock: o = RCU2(a [+ RCU1(skip)]); o = out_conv(upsample2x(o)).
  void fusion(const std::string& p, const DeviceTensor& a, const DeviceTensor* skip, const DeviceTensor& out,
              const std::string& tag) {
    const int64_t F = a.shape[1], h = a.shape[2], wd = a.shape[3];
    DeviceTensor sum = a;
    if (skip) {
      auto r1 = tensor(tag + "_rcu1", F, h, wd);
      rcu(p + "resConfUnit1.", *skip, r1, tag + "_tmp");
      sum = tensor(tag + "_sum", F, h, wd);
      ops::record_add(cs, a, r1, sum);
    }
    auto r2 = tensor(tag + "_rcu2", F, h, wd);
    rcu(p + "resConfUnit2.", sum, r2, tag + "_tmp");
    auto up = tensor(tag + "_up", F, 2 * h, 2 * wd);
    ops::record_upsample_bilinear2x(cs, r2, up);
    conv(p + "out_conv.", up, out, 1, 0);
  }
};

}  // namespace

void record_head(CommandStream& cs, Context& ctx, Workspace& ws, const DeviceWeights& w, const std::string& prefix,
                 const NetworkConfig& cfg, const TokenGrid& g, const std::vector<DeviceTensor>& decout,
                 const DeviceTensor& head_raw) {
  if (cfg.head == HeadKind::Dpt && g.batch > 1) {
    // One sample at a time: the full-resolution DPT activations of a whole batch
    // (8 x 128 x 384 x 512 floats = 805 MB per tensor at 512x384) would not fit
    // small heaps, and the convolutions gain nothing from batching.
    const int64_t N = g.tokens();
    const TokenGrid one{1, g.h, g.w};
    const int64_t per_raw = head_raw.numel() / g.batch;
    for (int64_t b = 0; b < g.batch; ++b) {
      std::vector<DeviceTensor> dec;
      for (auto& t : decout) dec.push_back(t.view(b * N * t.shape.back(), {N, t.shape.back()}));
      record_head(cs, ctx, ws, w, prefix, cfg, one, dec,
                  head_raw.view(b * per_raw, {1, head_raw.shape[1], head_raw.shape[2], head_raw.shape[3]}));
    }
    return;
  }
  const int64_t B = g.batch, h = g.h, wd = g.w, P = cfg.patch_size;
  if (int(decout.size()) != cfg.dec_depth + 1)
    throw Error("head: expected " + std::to_string(cfg.dec_depth + 1) + " decoder outputs");
  if (cfg.head == HeadKind::Linear) {
    const auto& pw = w.linear(prefix + "proj.weight");
    auto feat = ws.get("head_linear", {g.rows(), pw.n});
    ops::LinearOptions o;
    o.bias = w.get(prefix + "proj.bias");
    ops::record_linear(cs, decout.back(), pw, feat, o);
    ops::record_pixel_shuffle(cs, feat.view(0, {B, g.tokens(), pw.n}), head_raw, int(P));
    return;
  }
  DptContext d{cs, ctx, ws, w, B};
  const std::string dp = prefix + "dpt.";
  const auto hooks = cfg.dpt_hooks();
  const auto& L = cfg.dpt_layer_dims;
  const int64_t F = cfg.dpt_feature_dim;

  // Hook k: tokens -> NCHW -> 1x1 conv (-> resampling) -> layer_rn 3x3 conv to F channels.
  std::vector<DeviceTensor> rn(4);
  for (int k = 0; k < 4; ++k) {
    const DeviceTensor& tok = decout[size_t(hooks[size_t(k)])];
    const int64_t C = tok.shape.back();
    auto nchw = d.tensor("dpt_nchw", C, h, wd);
    ops::record_tokens_to_nchw(cs, tok.view(0, {B, g.tokens(), C}), nchw);
    const std::string ap = dp + "act_postprocess." + std::to_string(k) + ".";
    auto proj = d.tensor("dpt_proj", L[size_t(k)], h, wd);
    d.conv(ap + "0.", nchw, proj, 1, 0);
    DeviceTensor feat = proj;
    if (k == 0 || k == 1) {
      const int s = k == 0 ? 4 : 2;
      feat = d.tensor("dpt_act", L[size_t(k)], s * h, s * wd);
      ops::record_conv_transpose(cs, proj, w.get(ap + "1.weight"), &w.get(ap + "1.bias"), feat, s);
    } else if (k == 3) {
      feat = d.tensor("dpt_act", L[3], (h - 1) / 2 + 1, (wd - 1) / 2 + 1);
      d.conv(ap + "1.", proj, feat, 2, 1);
    }
    rn[size_t(k)] = d.tensor("dpt_rn" + std::to_string(k), F, feat.shape[2], feat.shape[3]);
    d.conv(dp + "scratch.layer" + std::to_string(k + 1) + "_rn.", feat, rn[size_t(k)], 1, 1, false, nullptr,
           /*bias=*/false);
  }

  // Fusion from the coarsest level; RefineNet4's output is cropped to layer 3's grid (odd grids).
  auto p4_full = d.tensor("dpt_path4_full", F, 2 * rn[3].shape[2], 2 * rn[3].shape[3]);
  d.fusion(refinenet(prefix, 4), rn[3], nullptr, p4_full, "rf4");
  DeviceTensor p4 = p4_full;
  if (p4_full.shape[2] != h || p4_full.shape[3] != wd) {
    p4 = d.tensor("dpt_path4", F, h, wd);
    ops::record_crop(cs, p4_full, p4);
  }
  auto p3 = d.tensor("dpt_path3", F, 2 * h, 2 * wd);
  d.fusion(refinenet(prefix, 3), p4, &rn[2], p3, "rf3");
  auto p2 = d.tensor("dpt_path2", F, 4 * h, 4 * wd);
  d.fusion(refinenet(prefix, 2), p3, &rn[1], p2, "rf2");
  auto p1 = d.tensor("dpt_path1", F, 8 * h, 8 * wd);
  d.fusion(refinenet(prefix, 1), p2, &rn[0], p1, "rf1");

  // Output convs: 3x3 -> bilinear x2 -> 3x3 -> ReLU -> 1x1 to 4 channels.
  const auto& h0 = w.get(dp + "head.0.weight");
  auto t0 = d.tensor("dpt_head0", h0.shape[0], 8 * h, 8 * wd);
  d.conv(dp + "head.0.", p1, t0, 1, 1);
  auto t1 = d.tensor("dpt_head_up", h0.shape[0], 16 * h, 16 * wd);
  ops::record_upsample_bilinear2x(cs, t0, t1);
  auto t2 = d.tensor("dpt_head2", cfg.dpt_last_dim, 16 * h, 16 * wd);
  d.conv(dp + "head.2.", t1, t2, 1, 1);
  // The ReLU after head.2 is applied on load by the last 1x1 conv.
  d.conv(dp + "head.4.", t2, head_raw, 1, 0, /*relu_input=*/true);
}

}  // namespace r3
