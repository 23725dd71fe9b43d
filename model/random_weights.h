#pragma once
// Deterministic random weights for any architecture, generated on demand per
// checkpoint key, so benchmarks and memory measurements need no download.
// Scales keep activations in a sane range (LayerNorm weights 1, biases small,
// matrices ~U(-1/sqrt(fan_in), 1/sqrt(fan_in))).
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "model/architecture/model_description.h"
#include "model/device_weights.h"

namespace r3 {

class RandomWeights {
 public:
  RandomWeights(const ModelDescription& cfg, uint32_t seed = 1);
  // Generates (and caches until release()) the tensor for `key`.
  const HostTensor& get(const std::string& key);
  WeightLookup lookup() {
    return [this](const std::string& k) -> const HostTensor& { return get(k); };
  }
  void release() { cache_.clear(); }

 private:
  uint32_t seed_;
  std::map<std::string, std::vector<int64_t>> shapes_;
  std::map<std::string, HostTensor> cache_;
};

}  // namespace r3
