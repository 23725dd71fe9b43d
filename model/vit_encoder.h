#pragma once
// The ViT encoder: patch embedding (Conv 16x16 stride 16), blocks with 2D RoPE,
// final LayerNorm. Used for the target/DUSt3R encoder (3 channels) and the
// Regist3R reference encoder (7 channels: RGB, normalised XYZ, confidence).
#include <string>
#include <vector>

#include "model/architecture/model_description.h"
#include "model/architecture/weight_names.h"
#include "model/device_weights.h"
#include "model/transformer.h"

namespace r3 {

// img [B, Cin, H, W] -> out [B*N, enc_dim] (after the final norm).
void record_encoder(CommandStream& cs, Workspace& ws, const DeviceWeights& w, const EncoderNames& n,
                    const ModelDescription& cfg, const TokenGrid& grid, const DeviceTensor& img,
                    const DeviceTensor& out);

}  // namespace r3
