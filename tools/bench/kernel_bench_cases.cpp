// The shapes of the real model at 512x384 (768 tokens) and 224x224 (196 tokens).
#include <memory>

#include "runtime/ops/linear.h"
#include "tools/bench/kernel_bench.h"

namespace r3::bench {
namespace {

DeviceTensor filled(Context& ctx, std::vector<int64_t> shape, float scale, const char* label) {
  auto t = DeviceTensor::create(ctx, std::move(shape), DType::F32, label);
  std::vector<float> v(static_cast<size_t>(t.numel()));
  uint32_t s = 12345;
  for (auto& x : v) {
    s = s * 1664525u + 1013904223u;
    x = scale * (float(s >> 8) / float(1 << 24) - 0.5f);
  }
  t.upload(v);
  return t;
}

KernelBenchCase linear_case(int64_t M, int64_t K, int64_t N, bool gelu = false) {
  KernelBenchCase c;
  c.name = gelu ? "linear+gelu" : "linear";
  c.shape = std::to_string(M) + "x" + std::to_string(K) + "x" + std::to_string(N);
  c.flops = 2.0 * double(M) * double(N) * double(K);
  c.setup = [=](Context& ctx) {
    auto x = std::make_shared<DeviceTensor>(filled(ctx, {M, K}, 1.f, "x"));
    auto w = std::make_shared<DeviceTensor>(filled(ctx, {N, K}, 0.05f, "w"));
    auto b = std::make_shared<DeviceTensor>(filled(ctx, {N}, 1.f, "b"));
    auto y = std::make_shared<DeviceTensor>(DeviceTensor::create(ctx, {M, N}, DType::F32, "y"));
    return std::function<void(CommandStream&)>([&ctx, x, w, b, y, gelu](CommandStream& cs) {
      ops::LinearOptions o;
      o.bias = b.get();
      o.activation = gelu ? ops::Activation::Gelu : ops::Activation::None;
      ops::record_linear(cs, ctx, *x, *w, *y, o);
    });
  };
  return c;
}

}  // namespace

std::vector<KernelBenchCase> kernel_bench_cases() {
  std::vector<KernelBenchCase> cases;
  for (int64_t M : {768, 196}) {
    cases.push_back(linear_case(M, 1024, 3072));        // encoder qkv
    cases.push_back(linear_case(M, 1024, 1024));        // encoder proj
    cases.push_back(linear_case(M, 1024, 4096, true));  // encoder fc1 + GELU
    cases.push_back(linear_case(M, 4096, 1024));        // encoder fc2
    cases.push_back(linear_case(M, 768, 2304));         // decoder qkv
    cases.push_back(linear_case(M, 768, 3072, true));   // decoder fc1 + GELU
    cases.push_back(linear_case(M, 3072, 768));         // decoder fc2
    cases.push_back(linear_case(M, 1024, 768));         // decoder_embed
  }
  return cases;
}

}  // namespace r3::bench
