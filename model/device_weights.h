#pragma once
// Weights on the device, organised in residency groups (one per
// network stage: "target encoder", "reference encoder", ...). A group is
// uploaded when a stage requires it, packed into a few large buffers (each
// tensor a 256-byte aligned range), and evicted (least recently used first)
// when another stage needs the memory: full-size checkpoints exceed small
// device heaps (lavapipe: 2 GiB) but every single stage fits.
// Each tensor is stored in the layout its weight-table row names
// (model/architecture/weight_spec.h): Linear weights repacked on the host while they are
// uploaded into the tiled GEMM's layout (ops::pack_linear_weight), Conv2d
// filters into the conv kernel's (ops::pack_conv2d_weight_into), the rest as
// they are. The device holds one copy of each, counted in its group's bytes
// and evicted with it.
// Storage: float32, or float16 for the large weight matrices and filters
// (every ".weight" with 2 or more dims; biases, norms and embeddings stay
// float32): half the memory, accumulation stays float32 in every kernel.
#include <functional>
#include <list>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/host_tensor.h"
#include "model/architecture/weight_spec.h"
#include "runtime/buffer.h"
#include "runtime/ops/conv2d.h"
#include "runtime/ops/linear.h"

namespace r3 {

class Context;

// Returns the host tensor stored under a key; throws r3::Error naming a missing key.
using WeightLookup = std::function<const HostTensor&(const std::string& key)>;

enum class WeightStorage { F32, F16 };
const char* weight_storage_name(WeightStorage s);  // "f32" / "f16"
// "f32", "f16" or "auto" (f16 where the device reads float16 texel buffers,
// else f32); anything else is an error naming the value.
WeightStorage parse_weight_storage(const std::string& name, const Context& ctx);

class DeviceWeights {
 public:
  DeviceWeights(Context& ctx, WeightLookup lookup, WeightStorage storage = WeightStorage::F32);
  WeightStorage storage() const { return storage_; }

  // Registers weight-table rows, each in the group named by its stage; every
  // key is looked up and its shape checked now, so a bad checkpoint fails
  // before any device work. Nothing is uploaded yet.
  void add(const std::vector<WeightSpec>& specs);
  // Makes the groups resident, evicting others if the device heap would
  // otherwise overflow (keeping `reserve_bytes` free for activations).
  void require(const std::vector<std::string>& groups, size_t reserve_bytes = size_t(384) << 20);
  // Uploads every group (small models).
  void require_all();
  // Evicts every group (another network needs the device memory).
  void release_all();
  // Evicts the least recently used resident group not in `keep`; false if none.
  bool evict_lru_except(const std::vector<std::string>& keep);

  const DeviceTensor& get(const std::string& key) const;  // throws if absent or not resident
  const ops::PackedLinearWeight& linear(const std::string& key) const;  // a packed Linear weight
  const ops::PackedConv2dWeight& conv2d(const std::string& key) const;  // a packed Conv2d filter
  size_t group_bytes(const std::string& group) const;  // on the device when resident, layouts included
  size_t total_bytes() const;       // all groups
  size_t resident_bytes() const;
  size_t upload_count() const { return uploads_; }
  double upload_seconds() const { return upload_seconds_; }  // packing, conversion and copies
  std::vector<std::string> groups() const;

 private:
  struct Entry {
    std::string key;           // checkpoint key
    const HostTensor* source;
    WeightLayout layout;
  };
  struct Group {
    std::vector<Entry> tensors;
    size_t bytes = 0;
    bool resident = false;
    std::vector<std::shared_ptr<Buffer>> buffers;
  };
  DType stored_dtype(const Entry& e) const;
  size_t stored_bytes(const Entry& e) const;
  size_t device_bytes(const Entry& e) const;  // padded to the alignment
  void stage(const Entry& e, std::byte* dst) const;
  void make_resident(const Entry& e, const std::shared_ptr<Buffer>& buf, size_t offset);
  void upload(const std::string& name, Group& g);
  void evict(const std::string& name, Group& g);

  Context& ctx_;
  WeightLookup lookup_;
  WeightStorage storage_;
  std::map<std::string, Group> groups_;
  std::map<std::string, std::string> group_of_;    // key -> group (each key listed once)
  std::map<std::string, DeviceTensor> resident_;   // key -> tensor
  std::map<std::string, ops::PackedLinearWeight> resident_linear_;  // packed Linear weights
  std::map<std::string, ops::PackedConv2dWeight> resident_conv_;    // packed Conv2d filters
  std::list<std::string> lru_;                     // resident groups, most recent at the back
  size_t uploads_ = 0;
  double upload_seconds_ = 0;
  std::vector<std::byte> staging_;  // for devices without host-visible memory
};

}  // namespace r3
