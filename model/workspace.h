#pragma once
// Activation memory reused across layers and calls: each named slot is one
// buffer that grows to the largest request and is handed out as a view. The
// command stream's hazard tracking orders reuse within a batch.
#include <map>
#include <string>
#include <vector>

#include "runtime/buffer.h"

namespace r3 {

class Context;

class Workspace {
 public:
  explicit Workspace(Context& ctx) : ctx_(ctx) {}
  // A float32 tensor of `shape` in slot `slot` (contents undefined).
  DeviceTensor get(const std::string& slot, std::vector<int64_t> shape);
  size_t bytes() const;
  void clear() { slots_.clear(); }

 private:
  Context& ctx_;
  std::map<std::string, std::shared_ptr<Buffer>> slots_;
};

}  // namespace r3
