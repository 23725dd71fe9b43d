#include "model/random_weights.h"

#include <cmath>
#include <random>

#include "model/networks.h"

namespace r3 {

RandomWeights::RandomWeights(const NetworkConfig& cfg, uint32_t seed) : seed_(seed) {
  for (auto& [k, s] : network_weight_keys(cfg)) shapes_[k] = s;
}

const HostTensor& RandomWeights::get(const std::string& key) {
  auto c = cache_.find(key);
  if (c != cache_.end()) return c->second;
  auto it = shapes_.find(key);
  if (it == shapes_.end()) throw Error("random weights: no tensor '" + key + "' in this architecture");
  const auto& shape = it->second;
  int64_t n = 1;
  for (auto d : shape) n *= d;
  std::vector<float> v(static_cast<size_t>(n));
  uint32_t h = seed_;
  for (char ch : key) h = h * 16777619u ^ uint8_t(ch);
  std::mt19937 rng(h);
  const bool is_norm = key.find("norm") != std::string::npos && shape.size() == 1;
  const bool is_bias = key.size() > 4 && key.compare(key.size() - 4, 4, "bias") == 0;
  if (is_norm && !is_bias) {
    std::fill(v.begin(), v.end(), 1.0f);
  } else {
    int64_t fan_in = shape.size() >= 2 ? n / shape[0] : 1;
    float a = is_bias ? 0.02f : 1.0f / std::sqrt(float(std::max<int64_t>(fan_in, 1)));
    std::uniform_real_distribution<float> d(-a, a);
    for (auto& x : v) x = d(rng);
  }
  return cache_.emplace(key, HostTensor::from_floats(shape, std::move(v))).first->second;
}

}  // namespace r3
