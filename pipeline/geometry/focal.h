#pragma once
// dust3r.post_process.estimate_focal_knowing_depth(..., focal_mode='weiszfeld')
// as DirectRegister calls it: one focal for a pointmap
// in its own camera frame, principal point (W/2, H/2), integer pixel centres.

#include <limits>

namespace r3 {

// pts3d: H*W*3 floats (row-major, XYZ per pixel). r = (X/Z, Y/Z) in float32 with
// NaN/±inf set to 0; f0 = mean(r.p)/mean(r.r), then 10 Weiszfeld iterations with
// weights 1/max(||p - f r||, 1e-8); finally f is clipped to
// [min_factor, max_factor] * max(H,W) / (2 tan 30°) (the official defaults 0 and
// +inf, i.e. f >= 0). Reductions are in double. Throws r3::Error if H or W <= 0,
// or if the focal is undefined (no pixel with a usable ray: the official would return NaN).
double estimate_focal_weiszfeld(const float* pts3d, int H, int W, double min_factor = 0.0,
                                double max_factor = std::numeric_limits<double>::infinity());

}  // namespace r3
