#pragma once
// The linear head's pixel shuffle, straight from token rows: proj(tokens)
// [B, N, C*r*r] -> transpose/view [B, C*r*r, h, w] -> F.pixel_shuffle(r).
#include "runtime/command_stream.h"

namespace r3::ops {

// x: [B, N=h*w, C*r*r], y: [B, C, h*r, w*r] (h, w taken from y);
// y[b, c, r*ty+i, r*tx+j] = x[b, ty*w+tx, c*r*r + i*r + j].
void record_pixel_shuffle(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& y, int r);

}  // namespace r3::ops
