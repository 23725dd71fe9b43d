#include "model/heads.h"

#include "model/architecture/weight_names.h"
#include "runtime/ops/conv2d.h"
#include "runtime/ops/conv_transpose.h"
#include "runtime/ops/crop.h"
#include "runtime/ops/elementwise.h"
#include "runtime/ops/linear.h"
#include "runtime/ops/pixel_shuffle.h"
#include "runtime/ops/tokens_to_nchw.h"
#include "runtime/ops/upsample_bilinear.h"

namespace r3 {
namespace {

struct DptContext {
  CommandStream& cs;
  Workspace& ws;
  const DeviceWeights& w;
  const DptNames& n;
  int64_t B;

  // The conv under prefix `p` (a packed filter, see WeightLayout::Conv2d).
  void conv(const std::string& p, const DeviceTensor& x, const DeviceTensor& y, int stride, int pad,
            bool relu_input = false, const DeviceTensor* residual = nullptr, bool bias = true) {
    ops::Conv2dParams cp;
    cp.stride = stride;
    cp.pad = pad;
    cp.relu_input = relu_input;
    cp.residual = residual;
    ops::record_conv2d(cs, x, w.conv2d(keys::weight(p)), bias ? &w.get(keys::bias(p)) : nullptr, y, cp);
  }
  DeviceTensor tensor(const std::string& slot, int64_t c, int64_t h, int64_t wd) {
    return ws.get(slot, {B, c, h, wd});
  }
  // ResidualConvUnit `unit` of fusion block `level` (pre-activation): x + conv2(relu(conv1(relu(x)))).
  void rcu(int level, int unit, const DeviceTensor& x, const DeviceTensor& out, const std::string& tmp) {
    auto t = tensor(tmp, x.shape[1], x.shape[2], x.shape[3]);
    conv(n.rcu_conv(level, unit, 1), x, t, 1, 1, /*relu_input=*/true);
    conv(n.rcu_conv(level, unit, 2), t, out, 1, 1, /*relu_input=*/true, &x);
  }
  // FeatureFusionBlock `level`: o = RCU2(a [+ RCU1(skip)]); o = out_conv(upsample2x(o)).
  void fusion(int level, const DeviceTensor& a, const DeviceTensor* skip, const DeviceTensor& out,
              const std::string& tag) {
    const int64_t F = a.shape[1], h = a.shape[2], wd = a.shape[3];
    DeviceTensor sum = a;
    if (skip) {
      auto r1 = tensor(tag + "_rcu1", F, h, wd);
      rcu(level, 1, *skip, r1, tag + "_tmp");
      sum = tensor(tag + "_sum", F, h, wd);
      ops::record_add(cs, a, r1, sum);
    }
    auto r2 = tensor(tag + "_rcu2", F, h, wd);
    rcu(level, 2, sum, r2, tag + "_tmp");
    auto up = tensor(tag + "_up", F, 2 * h, 2 * wd);
    ops::record_upsample_bilinear2x(cs, r2, up);
    conv(n.out_conv(level), up, out, 1, 0);
  }
};

}  // namespace

void record_head(CommandStream& cs, Workspace& ws, const DeviceWeights& w, const std::string& prefix,
                 const ModelDescription& cfg, const TokenGrid& g, const std::vector<DeviceTensor>& decout,
                 const DeviceTensor& head_raw) {
  if (cfg.head_type == ModelDescription::HeadType::Dpt && g.batch > 1) {
    // One sample at a time: the full-resolution DPT activations of a whole batch
    // (8 x 128 x 384 x 512 floats = 805 MB per tensor at 512x384) would not fit
    // small heaps, and the convolutions gain nothing from batching.
    const int64_t N = g.tokens();
    const TokenGrid one{1, g.h, g.w};
    const int64_t per_raw = head_raw.numel() / g.batch;
    for (int64_t b = 0; b < g.batch; ++b) {
      std::vector<DeviceTensor> dec;
      for (auto& t : decout) dec.push_back(t.view(b * N * t.shape.back(), {N, t.shape.back()}));
      record_head(cs, ws, w, prefix, cfg, one, dec,
                  head_raw.view(b * per_raw, {1, head_raw.shape[1], head_raw.shape[2], head_raw.shape[3]}));
    }
    return;
  }
  const int64_t B = g.batch, h = g.h, wd = g.w, P = cfg.patch_size;
  if (int(decout.size()) != cfg.dec_depth + 1)
    throw Error("head: expected " + std::to_string(cfg.dec_depth + 1) + " decoder outputs");
  if (cfg.head_type == ModelDescription::HeadType::Linear) {
    const std::string proj = prefix + keys::kLinearHeadProj;
    const auto& pw = w.linear(keys::weight(proj));
    auto feat = ws.get("head_linear", {g.rows(), pw.n});
    ops::LinearOptions o;
    o.bias = w.get(keys::bias(proj));
    ops::record_linear(cs, decout.back(), pw, feat, o);
    ops::record_pixel_shuffle(cs, feat.view(0, {B, g.tokens(), pw.n}), head_raw, int(P));
    return;
  }
  const DptNames n(prefix);
  DptContext d{cs, ws, w, n, B};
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
    auto proj = d.tensor("dpt_proj", L[size_t(k)], h, wd);
    d.conv(n.act_postprocess(k, 0), nchw, proj, 1, 0);
    DeviceTensor feat = proj;
    if (k == 0 || k == 1) {
      const int s = k == 0 ? 4 : 2;
      const std::string up = n.act_postprocess(k, 1);
      feat = d.tensor("dpt_act", L[size_t(k)], s * h, s * wd);
      ops::record_conv_transpose(cs, proj, w.get(keys::weight(up)), &w.get(keys::bias(up)), feat, s);
    } else if (k == 3) {
      feat = d.tensor("dpt_act", L[3], (h - 1) / 2 + 1, (wd - 1) / 2 + 1);
      d.conv(n.act_postprocess(3, 1), proj, feat, 2, 1);
    }
    rn[size_t(k)] = d.tensor("dpt_rn" + std::to_string(k), F, feat.shape[2], feat.shape[3]);
    d.conv(n.layer_rn(k + 1), feat, rn[size_t(k)], 1, 1, false, nullptr, /*bias=*/false);
  }

  // Fusion from the coarsest level; RefineNet4's output is cropped to layer 3's grid (odd grids).
  auto p4_full = d.tensor("dpt_path4_full", F, 2 * rn[3].shape[2], 2 * rn[3].shape[3]);
  d.fusion(4, rn[3], nullptr, p4_full, "rf4");
  DeviceTensor p4 = p4_full;
  if (p4_full.shape[2] != h || p4_full.shape[3] != wd) {
    p4 = d.tensor("dpt_path4", F, h, wd);
    ops::record_crop(cs, p4_full, p4);
  }
  auto p3 = d.tensor("dpt_path3", F, 2 * h, 2 * wd);
  d.fusion(3, p4, &rn[2], p3, "rf3");
  auto p2 = d.tensor("dpt_path2", F, 4 * h, 4 * wd);
  d.fusion(2, p3, &rn[1], p2, "rf2");
  auto p1 = d.tensor("dpt_path1", F, 8 * h, 8 * wd);
  d.fusion(1, p2, &rn[0], p1, "rf1");

  // Output convs: 3x3 -> bilinear x2 -> 3x3 -> ReLU -> 1x1 to 4 channels.
  auto t0 = d.tensor("dpt_head0", cfg.dpt_head_mid_dim, 8 * h, 8 * wd);
  d.conv(n.head(0), p1, t0, 1, 1);
  auto t1 = d.tensor("dpt_head_up", cfg.dpt_head_mid_dim, 16 * h, 16 * wd);
  ops::record_upsample_bilinear2x(cs, t0, t1);
  auto t2 = d.tensor("dpt_head2", cfg.dpt_last_dim, 16 * h, 16 * wd);
  d.conv(n.head(2), t1, t2, 1, 1);
  // The ReLU after head.2 is applied on load by the last 1x1 conv.
  d.conv(n.head(4), t2, head_raw, 1, 0, /*relu_input=*/true);
}

}  // namespace r3
