#include "model/vit_encoder.h"

#include "runtime/ops/patch_embed.h"

namespace r3 {

std::vector<std::pair<std::string, std::vector<int64_t>>> encoder_weight_keys(const EncoderNames& n,
                                                                              const NetworkConfig& cfg,
                                                                              int in_channels) {
  const int64_t C = cfg.enc_dim, P = cfg.patch_size;
  std::vector<std::pair<std::string, std::vector<int64_t>>> k = {
      {n.patch_embed + "weight", {C, in_channels, P, P}}, {n.patch_embed + "bias", {C}}};
  for (int i = 0; i < cfg.enc_depth; ++i) {
    auto b = block_weight_keys(n.blocks + std::to_string(i) + ".", cfg.enc_dim, cfg.enc_mlp_dim, false);
    k.insert(k.end(), b.begin(), b.end());
  }
  k.push_back({n.norm + "weight", {C}});
  k.push_back({n.norm + "bias", {C}});
  return k;
}

void record_encoder(CommandStream& cs, Context& ctx, Workspace& ws, const DeviceWeights& w, const EncoderNames& n,
                    const NetworkConfig& cfg, const TokenGrid& g, const DeviceTensor& img,
                    const DeviceTensor& out) {
  const int64_t M = g.rows(), C = cfg.enc_dim;
  DeviceTensor x[2] = {ws.get("enc_a", {M, C}), ws.get("enc_b", {M, C})};
  ops::record_patch_embed(cs, img, w.get(n.patch_embed + "weight"), w.get(n.patch_embed + "bias"),
                          x[0].view(0, {g.batch, g.tokens(), C}), cfg.patch_size);
  const BlockShape shape{cfg.enc_dim, cfg.enc_heads, cfg.rope_base};
  for (int i = 0; i < cfg.enc_depth; ++i)
    record_block(cs, ctx, ws, w, n.blocks + std::to_string(i) + ".", shape, g, x[i % 2], x[(i + 1) % 2]);
  record_norm(cs, ctx, w, n.norm, x[cfg.enc_depth % 2], out);
}

}  // namespace r3
