#include "model/vit_encoder.h"

#include "runtime/ops/patch_embed.h"

namespace r3 {

void record_encoder(CommandStream& cs, Workspace& ws, const DeviceWeights& w, const EncoderNames& n,
                    const ModelDescription& cfg, const TokenGrid& g, const DeviceTensor& img,
                    const DeviceTensor& out) {
  const int64_t M = g.rows(), C = cfg.enc_embed_dim;
  DeviceTensor x[2] = {ws.get("enc_a", {M, C}), ws.get("enc_b", {M, C})};
  ops::record_patch_embed(cs, img, w.get(keys::weight(n.patch_embed)), w.get(keys::bias(n.patch_embed)),
                          x[0].view(0, {g.batch, g.tokens(), C}), cfg.patch_size);
  const BlockShape shape{cfg.enc_embed_dim, cfg.enc_num_heads, cfg.rope_base};
  for (int i = 0; i < cfg.enc_depth; ++i) record_block(cs, ws, w, n.block(i), shape, g, x[i % 2], x[(i + 1) % 2]);
  record_norm(cs, w, n.norm, x[cfg.enc_depth % 2], out);
}

}  // namespace r3
