#include "model/random_weights.h"

#include <cmath>

#include "model/architecture/weight_schema.h"

namespace r3 {

RandomWeights::RandomWeights(const ModelDescription& cfg, uint32_t seed) : seed_(seed) {
  for (const WeightSpec& s : weight_schema(cfg)) shapes_[s.name] = s.shape;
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
  // xorshift64*: a full-size model has ~800 M values, mt19937 + a distribution is too slow.
  uint64_t state = 0x9E3779B97F4A7C15ull ^ h;
  const bool is_norm = key.find("norm") != std::string::npos && shape.size() == 1;
  const bool is_bias = key.size() > 4 && key.compare(key.size() - 4, 4, "bias") == 0;
  if (is_norm && !is_bias) {
    std::fill(v.begin(), v.end(), 1.0f);
  } else {
    int64_t fan_in = shape.size() >= 2 ? n / shape[0] : 1;
    float a = is_bias ? 0.02f : 1.0f / std::sqrt(float(std::max<int64_t>(fan_in, 1)));
    for (auto& x : v) {
      state ^= state >> 12;
      state ^= state << 25;
      state ^= state >> 27;
      const uint32_t r = uint32_t((state * 2685821657736338717ull) >> 40);  // 24 bits
      x = a * (float(r) * (2.0f / 16777216.0f) - 1.0f);
    }
  }
  return cache_.emplace(key, HostTensor::from_floats(shape, std::move(v))).first->second;
}

}  // namespace r3
