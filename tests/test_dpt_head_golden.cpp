// The whole DPT head (DPTOutputAdapter_fix + postprocess) composed from the
// conv/layout ops, against the official PyTorch outputs of the dust3r_tiny
// golden case: decoder tokens dec{1,2}_{0,5,7,10} in, pts3d/conf out. This is
// also the reference composition for the model code (hooks, ReLU placement,
// residual order, out_conv after upsampling, crop of RefineNet4's output).
// Likewise the linear head on dust3r_tiny_linear.
#include <gtest/gtest.h>

#include <map>

#include "model/checkpoint/safetensors.h"
#include "runtime/ops/conv2d.h"
#include "runtime/ops/conv_transpose.h"
#include "runtime/ops/crop.h"
#include "runtime/ops/linear.h"
#include "runtime/ops/pixel_shuffle.h"
#include "runtime/ops/postprocess.h"
#include "runtime/ops/tokens_to_nchw.h"
#include "runtime/ops/upsample_bilinear.h"
#include "tests/support/golden.h"
#include "tests/support/vulkan_env.h"

using namespace r3;
using r3::test::compare;

namespace {

class DptHeadGoldenTest : public r3::test::VulkanTest {};

struct DptHeadRunner {
  Context& ctx;
  CommandStream& cs;
  const SafetensorsFile& weights;
  std::string prefix;  // "downstream_head1.dpt."

  DeviceTensor param(const std::string& name) const {
    const HostTensor& t = weights.at(prefix + name);
    return r3::test::upload(t.shape, t.to_float(), "weight");
  }
  bool has(const std::string& name) const { return weights.has(prefix + name); }
  DeviceTensor tensor(std::vector<int64_t> shape) const { return DeviceTensor::create(ctx, std::move(shape), DType::F32, "act"); }

  DeviceTensor conv(const DeviceTensor& x, const std::string& name, int stride, int pad, bool relu_input,
                    const DeviceTensor* residual = nullptr, const DeviceTensor* residual2 = nullptr) const {
    const DeviceTensor w = param(name + ".weight");
    const bool bias = has(name + ".bias");
    const DeviceTensor b = bias ? param(name + ".bias") : DeviceTensor{};
    DeviceTensor y = tensor({x.dim(0), w.dim(0), ops::conv2d_output_size(x.dim(2), w.dim(2), stride, pad),
                             ops::conv2d_output_size(x.dim(3), w.dim(3), stride, pad)});
    ops::Conv2dParams prm{stride, pad, relu_input, residual};
    prm.residual2 = residual2;
    ops::record_conv2d(cs, x, w, bias ? &b : nullptr, y, prm);
    return y;
  }
  DeviceTensor upsample(const DeviceTensor& x) const {
    DeviceTensor y = tensor({x.dim(0), x.dim(1), 2 * x.dim(2), 2 * x.dim(3)});
    ops::record_upsample_bilinear2x(cs, x, y);
    return y;
  }
  // RCU(x) = x + conv2(relu(conv1(relu(x)))) (+ extra, added last).
  DeviceTensor rcu(const DeviceTensor& x, const std::string& name, const DeviceTensor* extra = nullptr) const {
    DeviceTensor t = conv(x, name + ".conv1", 1, 1, true);
    return conv(t, name + ".conv2", 1, 1, true, &x, extra);
  }
  // FeatureFusionBlock: o = RCU2(a [+ RCU1(b)]); upsample x2; out_conv.
  DeviceTensor refinenet(int k, const DeviceTensor& a, const DeviceTensor* b) const {
    const std::string n = "scratch.refinenet" + std::to_string(k);
    DeviceTensor s = b ? rcu(*b, n + ".resConfUnit1", &a) : a;
    DeviceTensor o = rcu(s, n + ".resConfUnit2");
    return conv(upsample(o), n + ".out_conv", 1, 0, false);
  }

  // decout: the hooked token lists [B, N, C_k] for hooks [0, D/2, 3D/4, D].
  void run(const std::vector<DeviceTensor>& hooked, int64_t h, int64_t w, const DeviceTensor& pts, const DeviceTensor& conf) {
    std::vector<DeviceTensor> L;
    for (int k = 0; k < 4; ++k) {
      const DeviceTensor& tok = hooked[size_t(k)];
      DeviceTensor x = tensor({tok.dim(0), tok.dim(2), h, w});
      ops::record_tokens_to_nchw(cs, tok, x);
      const std::string ap = "act_postprocess." + std::to_string(k);
      x = conv(x, ap + ".0", 1, 0, false);
      if (k < 2) {
        const DeviceTensor wt = param(ap + ".1.weight"), bt = param(ap + ".1.bias");
        const int s = k == 0 ? 4 : 2;
        DeviceTensor y = tensor({x.dim(0), wt.dim(1), x.dim(2) * s, x.dim(3) * s});
        ops::record_conv_transpose(cs, x, wt, &bt, y, s);
        x = y;
      } else if (k == 3) {
        x = conv(x, ap + ".1", 2, 1, false);
      }
      const std::string rn = has("scratch.layer" + std::to_string(k + 1) + "_rn.weight")
                                 ? "scratch.layer" + std::to_string(k + 1) + "_rn"
                                 : "scratch.layer_rn." + std::to_string(k);
      L.push_back(conv(x, rn, 1, 1, false));
    }
    DeviceTensor p4full = refinenet(4, L[3], nullptr);
    DeviceTensor p4 = tensor({p4full.dim(0), p4full.dim(1), L[2].dim(2), L[2].dim(3)});
    ops::record_crop(cs, p4full, p4);
    DeviceTensor p3 = refinenet(3, p4, &L[2]);
    DeviceTensor p2 = refinenet(2, p3, &L[1]);
    DeviceTensor p1 = refinenet(1, p2, &L[0]);
    DeviceTensor y = conv(p1, "head.0", 1, 1, false);
    y = conv(upsample(y), "head.2", 1, 1, false);
    y = conv(y, "head.4", 1, 0, true);  // the ReLU between head.2 and head.4, applied on load
    ops::record_postprocess(cs, y, pts, conf);
  }
};

TEST_F(DptHeadGoldenTest, Dust3rTinyHeadsMatchPytorch) {
  R3_REQUIRE_GOLDEN(dir, "dust3r_tiny");
  const SafetensorsFile weights = SafetensorsFile::open(dir + "/hf/model.safetensors");
  const SafetensorsFile expected = SafetensorsFile::open(dir + "/expected.safetensors");
  const int64_t H = 64, W = 80, h = H / 16, w = W / 16, D = 10;  // case.json: 64x80, dec_depth 10
  for (int view = 1; view <= 2; ++view) {
    const std::string v = std::to_string(view);
    std::vector<DeviceTensor> hooked;
    for (int64_t hook : {int64_t(0), D * 2 / 4, D * 3 / 4, D}) {
      const HostTensor& t = expected.at("dec" + v + "_" + std::to_string(hook));
      hooked.push_back(r3::test::upload(t.shape, t.to_float(), "tokens"));
    }
    auto pts = r3::test::poisoned({1, H, W, 3}), conf = r3::test::poisoned({1, H, W});
    CommandStream cs(ctx());
    DptHeadRunner{ctx(), cs, weights, "downstream_head" + v + ".dpt."}.run(hooked, h, w, pts, conf);
    cs.submit_and_wait();
    auto cp = compare(pts.download(), expected.at("pts3d_" + v).to_float());
    auto cc = compare(conf.download(), expected.at("conf_" + v).to_float());
    EXPECT_TRUE(cp.within(1e-4)) << "pts3d_" << v << ": " << cp.str();
    EXPECT_TRUE(cc.within(1e-4)) << "conf_" << v << ": " << cc.str();
    std::printf("view %d: pts3d %s\n        conf  %s\n", view, cp.str().c_str(), cc.str().c_str());
  }
}

TEST_F(DptHeadGoldenTest, Dust3rTinyLinearHeadsMatchPytorch) {
  // LinearPts3d: proj(dec_D) [B,N,4*16*16] -> pixel shuffle 16 -> postprocess.
  R3_REQUIRE_GOLDEN(dir, "dust3r_tiny_linear");
  const SafetensorsFile weights = SafetensorsFile::open(dir + "/hf/model.safetensors");
  const SafetensorsFile expected = SafetensorsFile::open(dir + "/expected.safetensors");
  const int64_t H = 48, W = 64, D = 10;  // case.json: 48x64, dec_depth 10
  for (int view = 1; view <= 2; ++view) {
    const std::string v = std::to_string(view), head = "downstream_head" + v + ".proj.";
    const HostTensor& t = expected.at("dec" + v + "_" + std::to_string(D));
    auto tokens = r3::test::upload(t.shape, t.to_float(), "tokens");
    const HostTensor& hw = weights.at(head + "weight");
    const HostTensor& hb = weights.at(head + "bias");
    auto pw = r3::test::upload(hw.shape, hw.to_float()), pb = r3::test::upload(hb.shape, hb.to_float());
    auto feat = DeviceTensor::create(ctx(), {1, t.shape[1], hw.shape[0]}, DType::F32, "proj");
    auto out = DeviceTensor::create(ctx(), {1, 4, H, W}, DType::F32, "head out");
    auto pts = r3::test::poisoned({1, H, W, 3}), conf = r3::test::poisoned({1, H, W});
    CommandStream cs(ctx());
    ops::LinearOptions lo;
    lo.bias = pb;
    ops::record_linear(cs, tokens, pw, feat, lo);
    ops::record_pixel_shuffle(cs, feat, out, 16);
    ops::record_postprocess(cs, out, pts, conf);
    cs.submit_and_wait();
    auto cp = compare(pts.download(), expected.at("pts3d_" + v).to_float());
    auto cc = compare(conf.download(), expected.at("conf_" + v).to_float());
    EXPECT_TRUE(cp.within(1e-4)) << "pts3d_" << v << ": " << cp.str();
    EXPECT_TRUE(cc.within(1e-4)) << "conf_" << v << ": " << cc.str();
    std::printf("linear view %d: pts3d %s\n               conf  %s\n", view, cp.str().c_str(), cc.str().c_str());
  }
}

}  // namespace
