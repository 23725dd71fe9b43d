#include "model/device_weights.h"

#include <algorithm>

#include "runtime/context.h"

namespace r3 {
namespace {

constexpr size_t kAlign = 256;
constexpr size_t kChunk = size_t(256) << 20;

bool is_linear_weight(const std::string& key, const HostTensor& h) {
  return h.shape.size() == 2 && key.size() > 7 && key.compare(key.size() - 7, 7, ".weight") == 0;
}

size_t device_floats(const std::string& key, const HostTensor& h) {
  return is_linear_weight(key, h) ? size_t(ops::linear_packed_size(h.shape[0], h.shape[1])) : size_t(h.numel());
}

size_t padded_f32_bytes(const std::string& key, const HostTensor& h) {
  return (device_floats(key, h) * 4 + kAlign - 1) / kAlign * kAlign;
}

std::string mib(size_t b) { return std::to_string(b >> 20) + " MiB"; }

}  // namespace

void DeviceWeights::add_group(const std::string& name, const WeightKeys& keys) {
  Group& g = groups_[name];
  for (auto& [key, shape] : keys) {
    if (group_of_.count(key)) continue;  // shared tensors live in their first group
    const HostTensor& h = lookup_(key);
    if (h.shape != shape)
      throw Error("checkpoint tensor '" + key + "' has shape " + h.shape_str() + ", the architecture needs " +
                  shape_string(shape));
    if (h.dtype != DType::F32 && h.dtype != DType::F16 && h.dtype != DType::BF16 && h.dtype != DType::F64)
      throw Error("checkpoint tensor '" + key + "' has dtype " + dtype_name(h.dtype) + "; floats are needed");
    g.tensors.push_back({key, &h});
    g.bytes += padded_f32_bytes(key, h);
    group_of_[key] = name;
  }
}

void DeviceWeights::upload(const std::string& name, Group& g) {
  size_t i = 0;
  try {
    while (i < g.tensors.size()) {
      size_t j = i, size = 0;
      while (j < g.tensors.size()) {
        size_t b = padded_f32_bytes(g.tensors[j].first, *g.tensors[j].second);
        if (j > i && size + b > kChunk) break;
        size += b;
        ++j;
      }
      auto buf = Buffer::create(ctx_, size, name + " weights");
      g.buffers.push_back(buf);
      size_t off = 0;
      for (size_t k = i; k < j; ++k) {
        const std::string& key = g.tensors[k].first;
        const HostTensor& h = *g.tensors[k].second;
        DeviceTensor t;
        t.buffer = buf;
        t.offset = off;
        t.dtype = DType::F32;
        if (is_linear_weight(key, h)) {
          const int64_t N = h.shape[0], K = h.shape[1];
          std::vector<float> packed;
          if (h.dtype == DType::F32)
            packed = ops::pack_linear_weight(h.view<float>(), N, K);
          else
            packed = ops::pack_linear_weight(h.to_float(), N, K);
          buf->upload(packed.data(), packed.size() * 4, off);
          t.shape = {(K + 3) / 4, ops::linear_packed_columns(N), 4};
          resident_linear_[key] = ops::PackedLinearWeight{t, N, K};
        } else {
          t.shape = h.shape;
          if (h.dtype == DType::F32) {
            buf->upload(h.data, h.nbytes, off);
          } else {
            auto f = h.to_float();
            buf->upload(f.data(), f.size() * 4, off);
          }
          resident_[key] = std::move(t);
        }
        off += padded_f32_bytes(key, h);
      }
      i = j;
    }
  } catch (const Error& e) {
    evict(name, g);
    throw Error("stage '" + name + "' needs " + mib(g.bytes) + " of weights on the device: " + e.what() +
                " (try --weights f16 or a smaller --batch)");
  }
  g.resident = true;
  ++uploads_;
  lru_.push_back(name);
}

void DeviceWeights::evict(const std::string& name, Group& g) {
  for (auto& [key, h] : g.tensors) {
    resident_.erase(key);
    resident_linear_.erase(key);
  }
  g.buffers.clear();
  g.resident = false;
  lru_.remove(name);
}

void DeviceWeights::require(const std::vector<std::string>& names, size_t reserve_bytes) {
  size_t need = 0;
  for (auto& n : names) {
    auto it = groups_.find(n);
    if (it == groups_.end()) throw Error("no weight group '" + n + "'");
    if (!it->second.resident) need += it->second.bytes;
  }
  const size_t budget = ctx_.heap_budget();
  // When the whole model cannot stay resident, stages take turns anyway: keep
  // only what this stage needs, so its activations get the rest of the heap.
  const bool thrashing = total_bytes() + reserve_bytes > budget;
  // Otherwise evict least recently used groups not needed now until the new ones fit.
  for (auto it = lru_.begin(); it != lru_.end() && (thrashing || ctx_.allocated_bytes() + need + reserve_bytes > budget);) {
    std::string victim = *it++;
    if (std::find(names.begin(), names.end(), victim) != names.end()) continue;
    evict(victim, groups_[victim]);
  }
  for (auto& n : names) {
    Group& g = groups_[n];
    if (!g.resident) {
      upload(n, g);
    } else {
      lru_.remove(n);
      lru_.push_back(n);
    }
  }
}

void DeviceWeights::require_all() {
  std::vector<std::string> all;
  for (auto& [n, g] : groups_) all.push_back(n);
  require(all, 0);
}

void DeviceWeights::release_all() {
  for (auto& [n, g] : groups_)
    if (g.resident) evict(n, g);
}

const DeviceTensor& DeviceWeights::get(const std::string& key) const {
  auto it = resident_.find(key);
  if (it != resident_.end()) return it->second;
  auto g = group_of_.find(key);
  if (g == group_of_.end()) throw Error("weight '" + key + "' is not part of the architecture");
  throw Error("weight '" + key + "' of stage '" + g->second + "' is not resident on the device");
}

const ops::PackedLinearWeight& DeviceWeights::linear(const std::string& key) const {
  auto it = resident_linear_.find(key);
  if (it != resident_linear_.end()) return it->second;
  auto g = group_of_.find(key);
  if (g == group_of_.end()) throw Error("weight '" + key + "' is not part of the architecture");
  throw Error("linear weight '" + key + "' of stage '" + g->second + "' is not resident on the device");
}

size_t DeviceWeights::group_bytes(const std::string& group) const {
  auto it = groups_.find(group);
  return it == groups_.end() ? 0 : it->second.bytes;
}

size_t DeviceWeights::total_bytes() const {
  size_t b = 0;
  for (auto& [n, g] : groups_) b += g.bytes;
  return b;
}

size_t DeviceWeights::resident_bytes() const {
  size_t b = 0;
  for (auto& [n, g] : groups_)
    if (g.resident) b += g.bytes;
  return b;
}

std::vector<std::string> DeviceWeights::groups() const {
  std::vector<std::string> out;
  for (auto& [n, g] : groups_) out.push_back(n);
  return out;
}

}  // namespace r3
