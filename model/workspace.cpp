#include "model/workspace.h"

#include "runtime/error.h"
#include "runtime/ops/rope2d.h"

namespace r3 {

DeviceTensor Workspace::get(const std::string& slot, std::vector<int64_t> shape) {
  DeviceTensor t;
  t.shape = std::move(shape);
  t.dtype = DType::F32;
  auto& buf = slots_[slot];
  if (!buf || buf->size() < t.bytes()) {
    buf.reset();  // release the smaller one first
    try {
      buf = with_reclaim([&] { return Buffer::create(ctx_, t.bytes(), "activations:" + slot); },
                         "activations " + t.shape_str());
    } catch (...) {
      slots_.erase(slot);  // no empty slot left behind
      throw;
    }
  }
  t.buffer = buf;
  return t;
}

const DeviceTensor& Workspace::rope_table(int64_t positions, int64_t head_dim, float base) {
  const std::string key = std::to_string(positions) + "/" + std::to_string(head_dim) + "/" + std::to_string(base);
  auto it = rope_tables_.find(key);
  if (it == rope_tables_.end()) it = rope_tables_.emplace(key, ops::make_rope2d_table(ctx_, positions, head_dim, base)).first;
  return it->second;
}

const ops::PackedConv2dWeight& Workspace::packed_conv(CommandStream& cs, const std::string& key,
                                                       const DeviceTensor& w) {
  auto it = packed_convs_.find(key);
  if (it == packed_convs_.end())
    it = packed_convs_
             .emplace(key, with_reclaim([&] { return ops::record_pack_conv2d_weight(cs, w, key + " (packed)"); },
                                        "packed conv weights '" + key + "'"))
             .first;
  return it->second;
}

size_t Workspace::bytes() const {
  size_t b = 0;
  for (auto& [k, v] : slots_) b += v ? v->size() : 0;
  for (auto& [k, v] : packed_convs_) b += v.packed.bytes();
  return b;
}

}  // namespace r3
