#pragma once
// Analytical FLOP counts (2 per multiply-add) of the network stages for one
// image pair at H x W, used by `regist3r bench model` to report GFLOP/s.
#include <cstdint>

#include "model/architecture/model_description.h"

namespace r3 {

struct StageFlops {
  double target_encoder = 0;     // patch embed + blocks (one image)
  double reference_encoder = 0;  // Regist3R: 7-channel encoder
  double reference_decoder = 0;  // decoder_embed_ref + dec_depth-1 blocks
  double target_decoder = 0;     // decoder_embed + dec_depth decoder blocks (+ dec_norm)
  double head = 0;               // one head
};

StageFlops stage_flops(const ModelDescription& cfg, int64_t H, int64_t W);

}  // namespace r3
