#include "model/network_from_checkpoint.h"

namespace r3 {

NetworkConfig network_config_from(const ModelDescription& d) {
  NetworkConfig c;
  c.kind = d.kind == ModelDescription::Kind::Regist3R ? NetworkKind::Regist3R : NetworkKind::DUSt3R;
  c.patch_size = d.patch_size;
  c.enc_dim = d.enc_embed_dim;
  c.enc_depth = d.enc_depth;
  c.enc_heads = d.enc_num_heads;
  c.enc_mlp_dim = d.enc_mlp_dim;
  c.dec_dim = d.dec_embed_dim;
  c.dec_depth = d.dec_depth;
  c.dec_heads = d.dec_num_heads;
  c.dec_mlp_dim = d.dec_mlp_dim;
  c.rope_base = d.rope_base;
  c.ref_in_channels = d.ref_in_channels ? d.ref_in_channels : 7;
  c.head = d.head_type == ModelDescription::HeadType::Dpt ? HeadKind::Dpt : HeadKind::Linear;
  if (c.head == HeadKind::Dpt) {
    c.dpt_feature_dim = d.dpt_feature_dim;
    c.dpt_head_mid_dim = d.dpt_head_mid_dim;
    c.dpt_last_dim = d.dpt_last_dim;
    c.dpt_layer_dims = d.dpt_layer_dims;
  }
  if (d.depth_mode != "exp" || d.conf_mode != "exp" || d.head_out_channels != 4)
    throw Error("unsupported output modes: depth_mode '" + d.depth_mode + "', conf_mode '" + d.conf_mode +
                "' (only the public ('exp', -inf, inf) / ('exp', 1, inf) are implemented)");
  if (!(d.depth_min < -1e300 && d.depth_max > 1e300) || d.conf_min != 1 || !(d.conf_max > 1e300))
    throw Error("unsupported output mode bounds (only depth ('exp', -inf, inf) and conf ('exp', 1, inf))");
  return c;
}

LoadedModel load_model(const std::string& path) {
  LoadedModel m;
  m.checkpoint = std::make_shared<Checkpoint>(load_checkpoint(path));
  m.config = network_config_from(m.checkpoint->desc);
  return m;
}

}  // namespace r3
