#pragma once
// Bridges a loaded checkpoint to the network code: its description, checked
// to be one the networks can run, and its weights as a WeightLookup.
#include <memory>
#include <string>

#include "model/architecture/model_description.h"
#include "model/checkpoint/checkpoint.h"
#include "model/device_weights.h"

namespace r3 {

struct LoadedModel {
  std::shared_ptr<Checkpoint> checkpoint;
  ModelDescription config;  // checkpoint->desc
  WeightLookup lookup() const {
    auto c = checkpoint;
    return [c](const std::string& key) -> const HostTensor& { return c->weight(key); };
  }
};

// Loads a .pth, .safetensors or Hugging Face folder (throws r3::Error naming
// the file, or what the networks cannot run).
LoadedModel load_model(const std::string& path);

}  // namespace r3
