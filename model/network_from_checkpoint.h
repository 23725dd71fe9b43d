#pragma once
// Bridges a loaded checkpoint to the network code: its description becomes a
// NetworkConfig, its weights a WeightLookup.
#include <memory>
#include <string>

#include "model/architecture/network_config.h"
#include "model/checkpoint/checkpoint.h"
#include "model/device_weights.h"

namespace r3 {

NetworkConfig network_config_from(const ModelDescription& d);

struct LoadedModel {
  std::shared_ptr<Checkpoint> checkpoint;
  NetworkConfig config;
  WeightLookup lookup() const {
    auto c = checkpoint;
    return [c](const std::string& key) -> const HostTensor& { return c->weight(key); };
  }
};

// Loads a .pth, .safetensors or Hugging Face folder (throws r3::Error naming the file).
LoadedModel load_model(const std::string& path);

}  // namespace r3
