#include "runtime/ops/layer_norm.h"

#include "runtime/ops/op_util.h"

namespace r3::ops {

void record_layer_norm(CommandStream& cs, Context& ctx, const DeviceTensor& x, const DeviceTensor& gamma,
                       const DeviceTensor& beta, const DeviceTensor& y, float eps) {
  const std::string op = "layer_norm";
  require(!x.shape.empty() && x.shape.back() > 0, op, "input " + x.shape_str() + " has no channel dim");
  const int64_t C = x.shape.back();
  const int64_t M = x.numel() / C;
  require(M > 0, op, "input " + x.shape_str() + " is empty");
  require(gamma.numel() == C && beta.numel() == C, op,
          "gamma " + gamma.shape_str() + " and beta " + beta.shape_str() + " must have C=" + std::to_string(C) +
              " values");
  require(y.numel() == M * C && !y.shape.empty() && y.shape.back() == C, op,
          "output " + y.shape_str() + " does not match input " + x.shape_str());
  require(x.dtype == DType::F32 && gamma.dtype == DType::F32 && beta.dtype == DType::F32 && y.dtype == DType::F32,
          op, "float32 tensors only");
  require(eps >= 0.f, op, "eps must be >= 0");
  const bool same = y.buffer == x.buffer && y.offset == x.offset;
  require(same || y.buffer != x.buffer || y.offset >= x.offset + x.bytes() || x.offset >= y.offset + y.bytes(), op,
          "output partially overlaps the input");
  require(M * C < (int64_t(1) << 31), op, "input " + x.shape_str() + " too large for 32-bit indexing");
  const bool vec4 = C % 4 == 0 && x.offset % 16 == 0 && gamma.offset % 16 == 0 && beta.offset % 16 == 0 && y.offset % 16 == 0;
  SpecConstants sc;
  sc.set(0, 64).set(1, vec4 ? 1 : 0);
  const Kernel& k = ctx.kernels().get("layer_norm", sc);
  struct {
    int32_t M, C;
    float eps;
  } push{int32_t(M), int32_t(C), eps};
  const VkFormat fmt = vec4 ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT;
  cs.dispatch(k, {bind(x, fmt), bind(gamma, fmt), bind(beta, fmt), bind(y), bind(y)}, push, linear_groups(ctx, M, 64),
              "layer_norm " + std::to_string(M) + "x" + std::to_string(C));
}

}  // namespace r3::ops
