#pragma once
// One row of an architecture's weight table (model/architecture/weight_schema.h): a
// checkpoint tensor, the shape the architecture needs, the residency stage
// it is uploaded with, the layout the device keeps it in, and the part whose
// parameter count it adds to.
#include <cstdint>
#include <string>
#include <vector>

namespace r3 {

// How DeviceWeights stores a tensor on the device.
enum class WeightLayout {
  Plain,   // as in the checkpoint (biases, norms, patch embedding, transposed-conv filters)
  Linear,  // a Linear weight [out, in] in the tiled GEMM's layout (ops::pack_linear_weight)
  Conv2d,  // a Conv2d filter [out, in, kh, kw] in the conv kernel's layout (ops::pack_conv2d_weight_into)
};
const char* weight_layout_name(WeightLayout l);  // "plain", "linear", "conv2d"

struct WeightSpec {
  std::string name;              // checkpoint key
  std::vector<int64_t> shape;    // PyTorch layout
  std::string stage;             // residency group ("target encoder", ...)
  WeightLayout layout = WeightLayout::Plain;
  std::string part;              // parameter-count part ("encoder", "head1", ...)
};

}  // namespace r3
