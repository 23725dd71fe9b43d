#pragma once
// The weight table of an architecture: every checkpoint tensor it reads, with
// its shape, residency stage, device layout and parameter-count part, in a
// fixed order. Checkpoint validation and parameter counts (describe_model),
// the device residency groups (DeviceWeights), random checkpoints, `inspect`
// and the forward code's key names (model/architecture/weight_names.h) all come from here.
// For a DPT head only the `scratch.layer{k}_rn` name of each aliased pair is listed.
#include <string>
#include <vector>

#include "model/architecture/model_description.h"
#include "model/architecture/weight_spec.h"

namespace r3 {

// Residency stages (DeviceWeights groups), one per part of a forward pass.
inline constexpr const char* kStageTargetEncoder = "target encoder";
inline constexpr const char* kStageReferenceEncoder = "reference encoder";  // Regist3R
inline constexpr const char* kStageReferenceDecoder = "reference decoder";  // Regist3R
inline constexpr const char* kStageTargetDecoder = "target decoder";        // DUSt3R: both decoders
inline constexpr const char* kStageHead = "head";                           // DUSt3R: both heads

std::vector<WeightSpec> weight_schema(const ModelDescription& d);

// The rows of one stage, in table order.
std::vector<WeightSpec> weight_schema_stage(const ModelDescription& d, const std::string& stage);

}  // namespace r3
