#pragma once
// DUSt3R head postprocess (dust3r/heads/postprocess.py) for depth_mode 'exp'
// (no bounds) and conf_mode 'exp' with vmin 1:
// pts3d = v / max(|v|, 1e-8) * expm1(|v|) with v = out[:, 0:3], conf = 1 + exp(out[:, 3]).
#include "runtime/command_stream.h"

namespace r3::ops {

// head_out: [B, 4, H, W] (NCHW); pts3d: [B, H, W, 3]; conf: [B, H, W].
void record_postprocess(CommandStream& cs, const DeviceTensor& head_out, const DeviceTensor& pts3d,
                        const DeviceTensor& conf);

}  // namespace r3::ops
