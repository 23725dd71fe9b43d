// The shapes of the real model at 512x384 (768 tokens) and 224x224 (196 tokens).
#include <memory>

#include "runtime/ops/attention.h"
#include "runtime/ops/conv2d.h"
#include "runtime/ops/conv_transpose.h"
#include "runtime/ops/layer_norm.h"
#include "runtime/ops/linear.h"
#include "runtime/ops/patch_embed.h"
#include "runtime/ops/pixel_shuffle.h"
#include "runtime/ops/postprocess.h"
#include "runtime/ops/rope2d.h"
#include "runtime/ops/tokens_to_nchw.h"
#include "runtime/ops/upsample_bilinear.h"
#include "tools/bench/kernel_bench.h"

namespace r3::bench {
namespace {

std::vector<float> filled_values(int64_t n, float scale) {
  std::vector<float> v(static_cast<size_t>(n));
  uint32_t s = 12345;
  for (auto& x : v) {
    s = s * 1664525u + 1013904223u;
    x = scale * (float(s >> 8) / float(1 << 24) - 0.5f);
  }
  return v;
}

DeviceTensor filled(Context& ctx, std::vector<int64_t> shape, float scale, const char* label) {
  auto t = DeviceTensor::create(ctx, std::move(shape), DType::F32, label);
  t.upload(filled_values(t.numel(), scale));
  return t;
}

KernelBenchCase linear_case(int64_t M, int64_t K, int64_t N, bool gelu, ops::GemmVariant variant,
                            DType storage = DType::F32) {
  KernelBenchCase c;
  c.name = std::string(gelu ? "linear+gelu" : "linear") + (storage == DType::F16 ? "(f16 w)" : "");
  c.variant = ops::gemm_variant_name(variant);
  c.unavailable = [variant](const DeviceInfo& info) { return ops::gemm_variant_unavailable(info, variant); };
  c.shape = std::to_string(M) + "x" + std::to_string(K) + "x" + std::to_string(N);
  c.flops = 2.0 * double(M) * double(N) * double(K);
  c.setup = [=](Context& ctx) {
    auto x = std::make_shared<DeviceTensor>(filled(ctx, {M, K}, 1.f, "x"));
    // Packed on the host, as the model uploads Linear weights.
    auto w = std::make_shared<ops::PackedLinearWeight>(
        ops::upload_packed_linear_weight(ctx, filled_values(N * K, 0.05f), N, K, "w (packed)", storage));
    auto b = std::make_shared<DeviceTensor>(filled(ctx, {N}, 1.f, "b"));
    auto y = std::make_shared<DeviceTensor>(DeviceTensor::create(ctx, {M, N}, DType::F32, "y"));
    return std::function<void(CommandStream&)>([x, w, b, y, gelu, variant](CommandStream& cs) {
      ops::LinearOptions o;
      o.variant = variant;
      o.bias = *b;
      o.activation = gelu ? ops::Activation::Gelu : ops::Activation::None;
      ops::record_linear(cs, *x, *w, *y, o);
    });
  };
  return c;
}

template <class T>
std::shared_ptr<T> keep(T t) {
  return std::make_shared<T>(std::move(t));
}

KernelBenchCase attention_case(int64_t heads, int64_t n, int64_t d) {
  KernelBenchCase c;
  c.name = "attention";
  c.shape = std::to_string(heads) + "x" + std::to_string(n) + "x" + std::to_string(n) + "x" + std::to_string(d);
  const ops::AttentionParams a = ops::self_attention_params(1, n, heads, d);
  const int64_t C = heads * d;
  c.flops
 = ops::attention_flops(a);
  c.setup = [=](Context& ctx) {
    auto qkv = keep(filled(ctx, {n, 3 * C}, 1.f, "qkv"));
    auto out = keep(DeviceTensor::create(ctx, {n, C}, DType::F32, "out"));
    return std::function<void(CommandStream&)>(
        [qkv, out, a](CommandStream& cs) { ops::record_attention(cs, *qkv, *qkv, *qkv, *out, a); });
  };
  return c;
}

KernelBenchCase layer_norm_case(int64_t M, int64_t C, ops::LayerNormVariant variant) {
  KernelBenchCase c;
  c.name = "layer_norm";
  c.variant = ops::layer_norm_variant_name(variant);
  c.unavailable = [variant](const DeviceInfo& info) { return ops::layer_norm_variant_unavailable(info, variant); };
  c.shape = std::to_string(M) + "x" + std::to_string(C);
  c.bytes = 2.0 * double(M * C) * 4;
  c.setup = [=](Context& ctx) {
    auto x = keep(filled(ctx, {M, C}, 1.f, "x")), y = keep(DeviceTensor::create(ctx, {M, C}, DType::F32, "y"));
    auto g = keep(filled(ctx, {C}, 1.f, "g")), b = keep(filled(ctx, {C}, 1.f, "b"));
    return std::function<void(CommandStream&)>(
        [x, y, g, b, variant](CommandStream& cs) { ops::record_layer_norm(cs, *x, *g, *b, *y, 1e-6f, variant); });
  };
  return c;
}

KernelBenchCase rope_case(int64_t h, int64_t w, int64_t heads, int64_t d) {
  KernelBenchCase c;
  c.name = "rope2d";
  const int64_t M = h * w, C = heads * d;
  c.shape = std::to_string(M) + "x" + std::to_string(3 * C);
  c.bytes = 2.0 * double(M * 2 * C) * 4;
  c.setup = [=](Context& ctx) {
    auto t = keep(filled(ctx, {M, 3 * C}, 1.f, "qkv"));
    auto table = keep(ops::make_rope2d_table(ctx, std::max(h, w), d, 100.f));
    ops::RopeParams r;
    r.tokens_per_image = M;
    r.grid_w = w;
    r.row_stride = 3 * C;
    r.num_heads = 2 * heads;
    r.head_dim = d;
    return std::function<void(CommandStream&)>([t, table, r](CommandStream& cs) {
      auto p = r;
      p.table = table.get();
      ops::record_rope2d(cs, *t, p);
    });
  };
  return c;
}

KernelBenchCase conv_case(int64_t cin, int64_t cout, int64_t k, int64_t H, int64_t W, int stride = 1) {
  KernelBenchCase c;
  c.name = "conv" + std::to_string(k) + "x" + std::to_string(k) + (stride > 1 ? "s2" : "");
  c.shape = std::to_string(cin) + "->" + std::to_string(cout) + "@" + std::to_string(H) + "x" + std::to_string(W);
  const int pad = int(k / 2);
  const int64_t Ho = ops::conv2d_output_size(H, k, stride, pad), Wo = ops::conv2d_output_size(W, k, stride, pad);
  c.flops = 2.0 * double(cout * Ho * Wo) * double(cin * k * k);
  c.setup = [=](Context& ctx) {
    auto x = keep(filled(ctx, {1, cin, H, W}, 1.f, "x"));
    auto w = keep(filled(ctx, {cout, cin, k, k}, 0.05f, "w"));
    auto b = keep(filled(ctx, {cout}, 1.f, "b"));
    auto y = keep(DeviceTensor::create(ctx, {1, cout, Ho, Wo}, DType::F32, "y"));
    CommandStream pack(ctx);
    auto packed = keep(ops::record_pack_conv2d_weight(pack, *w));
    pack.submit_and_wait();
    return std::function<void(CommandStream&)>([x, packed, b, y, stride, pad](CommandStream& cs) {
      ops::Conv2dParams p;
      p.stride = stride;
      p.pad = pad;
      ops::record_conv2d(cs, *x, *packed, b.get(), *y, p);
    });
  };
  return c;
}

KernelBenchCase patch_embed_case(int64_t cin, int64_t H, int64_t W) {
  KernelBenchCase c;
  c.name = "patch_embed";
  c.shape = std::to_string(cin) + "->1024@" + std::to_string(H) + "x" + std::to_string(W);
  c.flops = 2.0 * double(H / 16 * W / 16) * 1024 * double(cin * 256);
  c.setup = [=](Context& ctx) {
    auto img = keep(filled(ctx, {1, cin, H, W}, 1.f, "img"));
    auto w = keep(filled(ctx, {1024, cin, 16, 16}, 0.05f, "w"));
    auto b = keep(filled(ctx, {1024}, 1.f, "b"));
    auto t = keep(DeviceTensor::create(ctx, {1, H / 16 * W / 16, 1024}, DType::F32, "tokens"));
    return std::function<void(CommandStream&)>(
        [img, w, b, t](CommandStream& cs) { ops::record_patch_embed(cs, *img, *w, *b, *t, 16); });
  };
  return c;
}

// The DPT head's transposed convs (act_postprocess.0 / .1 at 512x384: 24x32 tokens).
KernelBenchCase conv_transpose_case(int64_t C, int stride, int64_t H, int64_t W) {
  KernelBenchCase c;
  c.name = "conv_transpose" + std::to_string(stride) + "x" + std::to_string(stride);
  c.shape = std::to_string(C) + "->" + std::to_string(C) + "@" + std::to_string(H) + "x" + std::to_string(W);
  c.flops = 2.0 * double(C * C * stride * stride * H * W);
  c.setup = [=](Context& ctx) {
    auto x = keep(filled(ctx, {1, C, H, W}, 1.f, "x"));
    auto w = keep(filled(ctx, {C, C, stride, stride}, 0.05f, "w"));
    auto b = keep(filled(ctx, {C}, 1.f, "b"));
    auto y = keep(DeviceTensor::create(ctx, {1, C, H * stride, W * stride}, DType::F32, "y"));
    return std::function<void(CommandStream&)>(
        [x, w, b, y, stride](CommandStream& cs) { ops::record_conv_transpose(cs, *x, *w, b.get(), *y, stride); });
  };
  return c;
}

// Memory-bound reshapes and resamplings of the DPT head and the output.
KernelBenchCase upsample_case(int64_t C, int64_t H, int64_t W) {
  KernelBenchCase c;
  c.name = "upsample_bilinear2x";
  c.shape = std::to_string(C) + "x" + std::to_string(H) + "x" + std::to_string(W);
  c.bytes = 4.0 * double(C * H * W) * (1 + 4);  // read once, write four times as many
  c.setup = [=](Context& ctx) {
    auto x = keep(filled(ctx, {1, C, H, W}, 1.f, "x"));
    auto y = keep(DeviceTensor::create(ctx, {1, C, 2 * H, 2 * W}, DType::F32, "y"));
    return std::function<void(CommandStream&)>([x, y](CommandStream& cs) { ops::record_upsample_bilinear2x(cs, *x, *y); });
  };
  return c;
}

KernelBenchCase tokens_to_nchw_case(int64_t h, int64_t w, int64_t C) {
  KernelBenchCase c;
  c.name = "tokens_to_nchw";
  c.shape = std::to_string(h * w) + "x" + std::to_string(C);
  c.bytes = 2 * 4.0 * double(h * w * C);
  c.setup = [=](Context& ctx) {
    auto t = keep(filled(ctx, {1, h * w, C}, 1.f, "tokens"));
    auto y = keep(DeviceTensor::create(ctx, {1, C, h, w}, DType::F32, "nchw"));
    return std::function<void(CommandStream&)>([t, y](CommandStream& cs) { ops::record_tokens_to_nchw(cs, *t, *y); });
  };
  return c;
}

KernelBenchCase pixel_shuffle_case(int64_t h, int64_t w, int64_t channels, int patch) {
  KernelBenchCase c;
  c.name = "pixel_shuffle";
  const int64_t C = channels * patch * patch;
  c.shape = std::to_string(h * w) + "x" + std::to_string(C) + "->" + std::to_string(channels) + "x" +
            std::to_string(h * patch) + "x" + std::to_string(w * patch);
  c.bytes = 2 * 4.0 * double(h * w * C);
  c.setup = [=](Context& ctx) {
    auto t = keep(filled(ctx, {1, h * w, C}, 1.f, "tokens"));
    auto y = keep(DeviceTensor::create(ctx, {1, channels, h * patch, w * patch}, DType::F32, "img"));
    return std::function<void(CommandStream&)>(
        [t, y, patch](CommandStream& cs) { ops::record_pixel_shuffle(cs, *t, *y, patch); });
  };
  return c;
}

KernelBenchCase postprocess_case(int64_t H, int64_t W) {
  KernelBenchCase c;
  c.name = "postprocess";
  c.shape = "4x" + std::to_string(H) + "x" + std::to_string(W);
  c.bytes = 4.0 * double(H * W) * (4 + 4);  // head_raw in, pts3d and conf out
  c.setup = [=](Context& ctx) {
    auto x = keep(filled(ctx, {1, 4, H, W}, 1.f, "head_raw"));
    auto pts = keep(DeviceTensor::create(ctx, {1, H, W, 3}, DType::F32, "pts3d"));
    auto conf = keep(DeviceTensor::create(ctx, {1, H, W}, DType::F32, "conf"));
    return std::function<void(CommandStream&)>(
        [x, pts, conf](CommandStream& cs) { ops::record_postprocess(cs, *x, *pts, *conf); });
  };
  return c;
}

const ops::GemmVariant kGemmVariants[] = {ops::GemmVariant::Auto, ops::GemmVariant::CpuTiled,
                                          ops::GemmVariant::SharedMemory, ops::GemmVariant::CoopMatrix};
const ops::LayerNormVariant kLayerNormVariants[] = {ops::LayerNormVariant::Auto, ops::LayerNormVariant::PerRow,
                                                    ops::LayerNormVariant::Subgroup};

// The variants of one op family named in `wanted` ("all": every one), else {Auto}.
template <class V, size_t N, class NameFn>
std::vector<V> selected(const V (&all)[N], NameFn name, const std::vector<std::string>& wanted) {
  std::vector<V> out;
  for (V v : all)
    for (auto& w : wanted)
      if (w == "all" || w == name(v)) {
        out.push_back(v);
        break;
      }
  if (out.empty()) out.push_back(all[0]);
  return out;
}

}  // namespace

std::vector<std::string> linear_variant_names() {
  std::vector<std::string> out;
  for (auto v : kGemmVariants) out.push_back(ops::gemm_variant_name(v));
  return out;
}

std::vector<std::string> layer_norm_variant_names() {
  std::vector<std::string> out;
  for (auto v : kLayerNormVariants) out.push_back(ops::layer_norm_variant_name(v));
  return out;
}

std::vector<KernelBenchCase> kernel_bench_cases(const std::vector<std::string>& variants) {
  std::vector<KernelBenchCase> cases;
  for (int64_t M : {768, 196})
    for (auto v : selected(kGemmVariants, ops::gemm_variant_name, variants)) {
      cases.push_back(linear_case(M, 1024, 3072, false, v));  // encoder qkv
      cases.push_back(linear_case(M, 1024, 1024, false, v));  // encoder proj
      cases.push_back(linear_case(M, 1024, 4096, true, v));   // encoder fc1 + GELU
      cases.push_back(linear_case(M, 4096, 1024, false, v));  // encoder fc2
      cases.push_back(linear_case(M, 768, 2304, false, v));   // decoder qkv
      cases.push_back(linear_case(M, 768, 3072, true, v));    // decoder fc1 + GELU
      cases.push_back(linear_case(M, 3072, 768, false, v));   // decoder fc2
      cases.push_back(linear_case(M, 1024, 768, false, v));   // decoder_embed
    }
  // Float16 weight storage (--weights f16), fp32 accumulation.
  for (int64_t M : {768, 196})
    for (auto v : selected(kGemmVariants, ops::gemm_variant_name, variants)) {
      cases.push_back(linear_case(M, 1024, 3072, false, v, DType::F16));
      cases.push_back(linear_case(M, 1024, 4096, true, v, DType::F16));
      cases.push_back(linear_case(M, 4096, 1024, false, v, DType::F16));
    }
  cases.push_back(attention_case(16, 768, 64));  // encoder self-attention at 512x384
  cases.push_back(attention_case(12, 768, 64));  // decoder
  cases.push_back(attention_case(16, 196, 64));  // 224x224
  for (auto v : selected(kLayerNormVariants, ops::layer_norm_variant_name, variants))
    cases.push_back(layer_norm_case(768, 1024, v));
  cases.push_back(rope_case(24, 32, 16, 64));
  // DPT head at 512x384 (h x w = 24 x 32 tokens).
  cases.push_back(conv_case(256, 256, 3, 96, 128));   // refinenet2 RCU
  cases.push_back(conv_case(256, 256, 3, 192, 256));  // refinenet1 RCU
  cases.push_back(conv_case(256, 128, 3, 192, 256));  // head.0
  cases.push_back(conv_case(128, 128, 3, 384, 512));  // head.2
  cases.push_back(conv_case(256, 256, 1, 192, 256));  // out_conv
  cases.push_back(conv_case(768, 768, 3, 24, 32, 2)); // act_postprocess.3
  cases.push_back(patch_embed_case(3, 384, 512));
  cases.push_back(patch_embed_case(7, 384, 512));
  cases.push_back(conv_transpose_case(96, 4, 24, 32));   // act_postprocess.0
  cases.push_back(conv_transpose_case(192, 2, 24, 32));  // act_postprocess.1
  cases.push_back(upsample_case(256, 96, 128));          // refinenet1 output
  cases.push_back(upsample_case(128, 192, 256));         // head.0 output
  cases.push_back(tokens_to_nchw_case(24, 32, 1024));
  cases.push_back(pixel_shuffle_case(24, 32, 4, 16));    // linear head
  cases.push_back(postprocess_case(384, 512));
  return cases;
}

}  // namespace r3::bench
