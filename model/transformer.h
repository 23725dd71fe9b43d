#pragma once
// ViT blocks of CroCo/DUSt3R/Regist3R (croco/models/blocks.py): the encoder
// Block (self-attention + MLP) and the DecoderBlock (self-attention,
// cross-attention to a memory with its own norm_y, MLP). Pre-norm, LayerNorm
// eps 1e-6, exact GELU, 2D RoPE on q and k.
#include <string>

#include "model/device_weights.h"
#include "model/workspace.h"
#include "runtime/command_stream.h"

namespace r3 {

// Token grid of one image: token n sits at row n / w, column n % w.
struct TokenGrid {
  int64_t batch = 1, h = 0, w = 0;
  int64_t tokens() const { return h * w; }
  int64_t rows() const { return batch * h * w; }
};

struct BlockShape {
  int dim = 0, heads = 0;
  float rope_base = 100.f;
  int head_dim() const { return dim / heads; }
};

constexpr float kLayerNormEps = 1e-6f;

// x_out = Block(x_in); x_in and x_out are [rows, dim] and must not alias.
void record_block(CommandStream& cs, Workspace& ws, const DeviceWeights& w, const std::string& prefix,
                  const BlockShape& shape, const TokenGrid& grid, const DeviceTensor& x_in,
                  const DeviceTensor& x_out);

// x_out = DecoderBlock(x_in, memory y); y has the grid `y_grid` (same batch).
void record_decoder_block(CommandStream& cs, Workspace& ws, const DeviceWeights& w,
                          const std::string& prefix, const BlockShape& shape, const TokenGrid& x_grid,
                          const DeviceTensor& x_in, const TokenGrid& y_grid, const DeviceTensor& y,
                          const DeviceTensor& x_out);

// y = LayerNorm(x) with the affine parameters `prefix`weight / bias.
void record_norm(CommandStream& cs, const DeviceWeights& w, const std::string& prefix,
                 const DeviceTensor& x, const DeviceTensor& y);

}  // namespace r3
