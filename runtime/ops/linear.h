#pragma once
// Linear layer as GEMM: y = x W^T (+ b), optional exact GELU, optional residual
// add, with W in PyTorch Linear layout [out, in].
#include "runtime/command_stream.h"

namespace r3::ops {

enum class Activation { None, Gelu };

struct LinearOptions {
  const DeviceTensor* bias = nullptr;      // [N]
  Activation activation = Activation::None;
  const DeviceTensor* residual = nullptr;  // [M, N], added after the activation
  int tile_m = 4, tile_n = 4;              // register tile per invocation
};

// x: [..., K] (M = numel / K rows), w: [N, K], y: [..., N] with M rows.
void record_linear(CommandStream& cs, Context& ctx, const DeviceTensor& x, const DeviceTensor& w,
                   const DeviceTensor& y, const LinearOptions& opt = {});

}  // namespace r3::ops
