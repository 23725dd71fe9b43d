#include "runtime/ops/layer_norm.h"

#include <algorithm>

#include "core/error.h"
#include "runtime/ops/layer_norm_shader.h"
#include "runtime/ops/op_util.h"

namespace r3::ops {

const char* layer_norm_variant_name(LayerNormVariant v) {
  switch (v) {
    case LayerNormVariant::Auto: return "auto";
    case LayerNormVariant::PerRow: return "per-row";
    case LayerNormVariant::Subgroup: return "subgroup";
  }
  return "?";
}

std::string layer_norm_variant_unavailable(const DeviceInfo& info, LayerNormVariant v) {
  if (v != LayerNormVariant::Subgroup) return "";
  if (!info.subgroup_arithmetic) return "device lacks subgroup arithmetic in compute shaders";
  if (info.subgroup_size == 0 || std::max<uint32_t>(64, info.subgroup_size) > info.max_workgroup_invocations)
    return "device subgroup size " + std::to_string(info.subgroup_size) + " does not fit a workgroup";
  return "";
}

LayerNormVariant resolve_layer_norm_variant(const DeviceInfo& info, LayerNormVariant v) {
  if (v != LayerNormVariant::Auto) return v;
  const bool gpu = !info.is_cpu() && !info.is_llvmpipe();
  return gpu && layer_norm_variant_unavailable(info, LayerNormVariant::Subgroup).empty() ? LayerNormVariant::Subgroup
                                                                                          : LayerNormVariant::PerRow;
}

void record_layer_norm(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& gamma,
                       const DeviceTensor& beta, const DeviceTensor& y, float eps, LayerNormVariant variant) {
  Context& ctx = cs.context();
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
  require_float32(op, {&x, &gamma, &beta, &y});
  require(eps >= 0.f, op, "eps must be >= 0");
  require_no_partial_overlap(op, y, {&x});
  require_int32_indexing(op, {M * C}, "input " + x.shape_str());

  const bool vec4 = C % 4 == 0 && x.offset % 16 == 0 && gamma.offset % 16 == 0 && beta.offset % 16 == 0 && y.offset % 16 == 0;
  const LayerNormVariant v = resolve_layer_norm_variant(ctx.info(), variant);
  if (auto why = layer_norm_variant_unavailable(ctx.info(), v); !why.empty())
    throw Error(op + ": the " + layer_norm_variant_name(v) + " variant cannot run: " + why);
  const bool subgroup = v == LayerNormVariant::Subgroup;
  // Subgroup variant: one subgroup per row, groups of at least 64 invocations.
  const uint32_t lanes = subgroup ? ctx.info().subgroup_size : 1;
  const uint32_t local = subgroup ? std::max<uint32_t>(64, lanes) : 64;
  SpecConstants sc;
  sc.set(LayerNormSpec::LocalSize, int32_t(local)).set(LayerNormSpec::Vec4, vec4 ? 1 : 0);
  const Kernel& k = ctx.kernels().get(subgroup ? "layer_norm_subgroup" : "layer_norm", sc);
  const LayerNormPush push{int32_t(M), int32_t(C), eps};

  const VkFormat fmt = vec4 ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT;
  cs.dispatch(k, {bind(x, fmt), bind(gamma, fmt), bind(beta, fmt), bind(y), bind(y)}, push,
              linear_groups(ctx, M * int64_t(lanes), local),
              std::string(subgroup ? "layer_norm(subgroup) " : "layer_norm ") + std::to_string(M) + "x" +
                  std::to_string(C));
}

}  // namespace r3::ops
