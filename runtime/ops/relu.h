#pragma once
// Elementwise ReLU, y = max(x, 0). (Where a convolution follows, prefer its
// Conv2dParams::relu_input, which applies the ReLU on load for free.)
#include "runtime/command_stream.h"

namespace r3::ops {

// x and y: the same number of elements, not overlapping.
void record_relu(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& y);

}  // namespace r3::ops
