#pragma once
// Prediction heads (dust3r/heads): the DPT head (act_postprocess with
// transposed convs, layer_rn, four fusion blocks with the crop after the first
// for odd grids, output convs, bilinear x2 with align_corners=True) and the
// linear head (pixel shuffle). Both end in head_raw [B, 4, H, W].
#include <string>
#include <vector>

#include "model/architecture/model_description.h"
#include "model/device_weights.h"
#include "model/transformer.h"
#include "model/workspace.h"

namespace r3 {

// The head under `prefix` ("downstream_head." or "downstream_head1.").
// decout: the decoder token list [enc, blk1, ..., blk_D] (D = dec_depth), each [B*N, dim].
// Writes head_raw [B, 4, H, W] with H = 16 h, W = 16 w.
void record_head(CommandStream& cs, Workspace& ws, const DeviceWeights& w, const std::string& prefix,
                 const ModelDescription& cfg, const TokenGrid& grid, const std::vector<DeviceTensor>& decout,
                 const DeviceTensor& head_raw);

}  // namespace r3
