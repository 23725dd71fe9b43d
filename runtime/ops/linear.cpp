#include "runtime/ops/linear.h"

#include "runtime/ops/op_util.h"

namespace r3::ops {

void record_linear(CommandStream& cs, Context& ctx, const DeviceTensor& x, const DeviceTensor& w,
                   const DeviceTensor& y, const LinearOptions& opt) {
  const std::string op = "linear";
  require(w.shape.size() == 2, op, "weight must be [N, K], got " + w.shape_str());
  const int64_t N = w.shape[0], K = w.shape[1];
  require(!x.shape.empty() && x.shape.back() == K, op, "input " + x.shape_str() + " does not end in K=" + std::to_string(K));
  const int64_t M = x.numel() / K;
  require(y.numel() == M * N && y.shape.back() == N, op, "output " + y.shape_str() + " is not [" + std::to_string(M) + ", " + std::to_string(N) + "]");
  require(!opt.bias || opt.bias->numel() == N, op, "bias must have " + std::to_string(N) + " values");
  require(!opt.residual || opt.residual->numel() == M * N, op, "residual must be [M, N]");
  require(x.dtype == DType::F32 && w.dtype == DType::F32 && y.dtype == DType::F32, op, "float32 tensors only");
  const bool vec4 = K % 4 == 0 && x.offset % 16 == 0 && w.offset % 16 == 0;
  SpecConstants sc;
  sc.set(0, 64).set(1, opt.tile_m).set(2, opt.tile_n).set(3, vec4 ? 1 : 0).set(4, opt.bias ? 1 : 0)
      .set(5, opt.activation == Activation::Gelu ? 1 : 0).set(6, opt.residual ? 1 : 0);
  const Kernel& k = ctx.kernels().get("gemm", sc);
  struct { int32_t M, N, K, tiles_n; } push{int32_t(M), int32_t(N), int32_t(K), int32_t(ceil_div(N, opt.tile_n))};
  const int64_t tiles = int64_t(ceil_div(M, opt.tile_m)) * push.tiles_n;
  const VkFormat in_fmt = vec4 ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT;
  cs.dispatch(k,
              {bind(x, in_fmt), bind(w, in_fmt), bind_optional(ctx, opt.bias), bind_optional(ctx, opt.residual),
               bind(y)},
              push, linear_groups(ctx, tiles, 64), "linear " + std::to_string(M) + "x" + std::to_string(N) + "x" + std::to_string(K));
}

}  // namespace r3::ops
