#pragma once
// LayerNorm over the last (channel) dim with affine weight and bias, as
// torch.nn.LayerNorm: y = (x - mean) / sqrt(var_biased + eps) * gamma + beta.
#include <string>

#include "runtime/command_stream.h"
#include "runtime/context.h"

namespace r3::ops {

// Kernel variants (issue #6). Auto: Subgroup on GPUs with subgroup arithmetic,
// PerRow on CPU devices (lavapipe). Tests and the bench force one.
// - PerRow: layer_norm.comp, one invocation per row.
// - Subgroup: layer_norm_subgroup.comp, one subgroup per row, subgroupAdd sums.
enum class LayerNormVariant { Auto, PerRow, Subgroup };
const char* layer_norm_variant_name(LayerNormVariant v);  // "auto", "per-row", "subgroup"
// Why `v` cannot run on the device ("" if it can).
std::string layer_norm_variant_unavailable(const DeviceInfo& info, LayerNormVariant v);
// The concrete variant Auto means on `info` (others unchanged).
LayerNormVariant resolve_layer_norm_variant(const DeviceInfo& info, LayerNormVariant v);

// x: [..., C] (M = numel / C rows, contiguous), gamma, beta: [C], y: same
// element count as x, written row-major [M, C]; y may be x itself (in place)
// or another tensor, but must not partially overlap x.
// The model uses eps = 1e-6 everywhere (the retrieval projector 1e-5).
void record_layer_norm(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& gamma,
                       const DeviceTensor& beta, const DeviceTensor& y, float eps,
                       LayerNormVariant variant = LayerNormVariant::Auto);

}  // namespace r3::ops
