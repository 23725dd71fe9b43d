#pragma once
// The smallest architectures the network code runs (width 32, depth 2, linear
// head): for tests of memory limits and errors, where only the shapes matter.
#include "model/architecture/model_description.h"

namespace r3::test {

inline ModelDescription tiny_description(ModelDescription::Kind kind) {
  ModelDescription cfg = ModelDescription::official(kind);
  cfg.enc_embed_dim = 32, cfg.enc_depth = 2, cfg.enc_num_heads = 2, cfg.enc_mlp_dim = 64;
  cfg.dec_embed_dim = 32, cfg.dec_depth = 2, cfg.dec_num_heads = 2, cfg.dec_mlp_dim = 64;
  cfg.head_type = ModelDescription::HeadType::Linear;
  return cfg;
}

}  // namespace r3::test
