#include "model/workspace.h"

namespace r3 {

DeviceTensor Workspace::get(const std::string& slot, std::vector<int64_t> shape) {
  DeviceTensor t;
  t.shape = std::move(shape);
  t.dtype = DType::F32;
  auto& buf = slots_[slot];
  if (!buf || buf->size() < t.bytes()) {
    buf.reset();  // release the smaller one first
    buf = Buffer::create(ctx_, t.bytes(), "activations:" + slot);
  }
  t.buffer = buf;
  return t;
}

size_t Workspace::bytes() const {
  size_t b = 0;
  for (auto& [k, v] : slots_) b += v->size();
  return b;
}

}  // namespace r3
