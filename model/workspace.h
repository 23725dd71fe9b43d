#pragma once
// Activation memory reused across layers and calls: each named slot is one
// buffer that grows to the largest request and is handed out as a view. The
// command stream's hazard tracking orders reuse within a batch. Besides the
// activations it holds the RoPE tables; weights, in every layout, belong to
// DeviceWeights.
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "core/error.h"
#include "runtime/buffer.h"
#include "runtime/command_stream.h"

namespace r3 {

class Context;

class Workspace {
 public:
  explicit Workspace(Context& ctx) : ctx_(ctx) {}
  // A float32 tensor of `shape` in slot `slot` (contents undefined).
  DeviceTensor get(const std::string& slot, std::vector<int64_t> shape);
  size_t bytes() const;
  void set_stage(std::string stage) { stage_ = std::move(stage); }  // named in out-of-memory errors
  // Called when an activation does not fit: frees some device memory (e.g.
  // evicts weights the current stage does not use) and returns whether it did;
  // the allocation is retried until it fits or nothing more can be freed.
  void set_reclaimer(std::function<bool()> reclaim) { reclaim_ = std::move(reclaim); }
  void clear() {
    slots_.clear();
    rope_tables_.clear();
  }
  // The 2D RoPE cos/sin table for `positions` rows and columns (built once per key).
  const DeviceTensor& rope_table(int64_t positions, int64_t head_dim, float base);

 private:
  // Runs an allocating `make`; while the device is out of memory and the
  // reclaimer frees something, tries again, else names the stage and `what`.
  template <class Make>
  auto with_reclaim(Make make, const std::string& what) {
    for (;;) {
      try {
        return make();
      } catch (const OutOfDeviceMemory& e) {
        if (reclaim_ && reclaim_()) continue;
        throw OutOfDeviceMemory("stage '" + stage_ + "': " + what + " do not fit: " + e.what() +
                                " (a smaller batch or image size, or float16 weights where they are float32, would need less)");
      }
    }
  }

  Context& ctx_;
  std::map<std::string, std::shared_ptr<Buffer>> slots_;
  std::map<std::string, DeviceTensor> rope_tables_;
  std::string stage_ = "?";
  std::function<bool()> reclaim_;
};

}  // namespace r3
