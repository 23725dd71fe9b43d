#pragma once
// LayerNorm over the last (channel) dim with affine weight and bias, as
// torch.nn.LayerNorm: y = (x - mean) / sqrt(var_biased + eps) * gamma + beta.
#include "runtime/command_stream.h"

namespace r3::ops {

// x: [..., C] (M = numel / C rows, contiguous), gamma, beta: [C], y: same
// element count as x, written row-major [M, C]; y may be x itself (in place)
// or another tensor, but must not partially overlap x.
// The model uses eps = 1e-6 everywhere (the retrieval projector 1e-5).
void record_layer_norm(CommandStream& cs, Context& ctx, const DeviceTensor& x, const DeviceTensor& gamma,
                       const DeviceTensor& beta, const DeviceTensor& y, float eps);

}  // namespace r3::ops
