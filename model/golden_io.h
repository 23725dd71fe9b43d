#pragma once
// Running a network on inputs named as in the golden cases (Regist3R: img_ref,
// pts_ref, conf_ref, img; DUSt3R: img1, img2) and naming its outputs (and
// intermediates) the same way. Shared by `regist3r forward` and the tests.
#include <string>
#include <vector>

#include "model/checkpoint/safetensors.h"
#include "model/networks.h"

namespace r3 {

// The order in which intermediates are compared: the first that diverges names
// the layer at fault.
std::vector<std::string> forward_tensor_order(const ModelDescription& cfg);

TensorMap run_forward(NetworkBase& net, const SafetensorsFile& inputs, bool intermediates);

// Builds the network for a checkpoint's kind.
std::unique_ptr<NetworkBase> make_network(Context& ctx, const ModelDescription& cfg, WeightLookup lookup,
                                          WeightStorage storage = WeightStorage::F32);

}  // namespace r3
