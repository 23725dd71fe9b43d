#pragma once
// The ViT encoder: patch embedding (Conv 16x16 stride 16), blocks with 2D RoPE,
// final LayerNorm. Used for the target/DUSt3R encoder (3 channels) and the
// Regist3R reference encoder (7 channels: RGB, normalised XYZ, confidence).
#include <string>
#include <vector>

#include "model/architecture/network_config.h"
#include "model/device_weights.h"
#include "model/transformer.h"

namespace r3 {

struct EncoderNames {
  std::string patch_embed;  // "patch_embed.proj."
  std::string blocks;       // "enc_blocks."
  std::string norm;         // "enc_norm."
  static EncoderNames target() { return {"patch_embed.proj.", "enc_blocks.", "enc_norm."}; }
  static EncoderNames reference() { return {"patch_embed_ref.proj.", "enc_blocks_ref.", "enc_norm_ref."}; }
};

std::vector<std::pair<std::string, std::vector<int64_t>>> encoder_weight_keys(const EncoderNames& n,
                                                                              const NetworkConfig& cfg,
                                                                              int in_channels);

// img [B, Cin, H, W] -> out [B*N, enc_dim] (after the final norm).
void record_encoder(CommandStream& cs, Context& ctx, Workspace& ws, const DeviceWeights& w, const EncoderNames& n,
                    const NetworkConfig& cfg, const TokenGrid& grid, const DeviceTensor& img,
                    const DeviceTensor& out);

}  // namespace r3
