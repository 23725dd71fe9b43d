#include "model/device_weights.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <chrono>
#include <cstring>

#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "core/format.h"
#include "core/invalid_setting.h"
#include "core/parallel.h"
#include "runtime/context.h"
#include "runtime/ops/conv2d_weight_layout.h"
#include "runtime/ops/linear_weight_layout.h"

namespace r3 {
namespace {

constexpr size_t kAlign = 256;
constexpr size_t kChunk = size_t(256) << 20;

bool is_weight_key(const std::string& key) {
  return key.size() > 7 && key.compare(key.size() - 7, 7, ".weight") == 0;
}

#if defined(__linux__)
// Advice `advice` on the pages holding a source tensor of at least 1 MiB
// (smaller ones are not worth a call). Advice only; failures are ignored.
void advise_source_pages(const void* p, size_t bytes, int advice) {
  const uintptr_t page = 4096;
  const uintptr_t begin = reinterpret_cast<uintptr_t>(p) & ~(page - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(p) + bytes + page - 1) & ~(page - 1);
  if (bytes >= (size_t(1) << 20)) (void)madvise(reinterpret_cast<void*>(begin), end - begin, advice);
}
#endif

// Maps the pages of a source tensor in one call before it is read: checkpoint
// tensors live in a file mapping, and a page fault per 4 KiB page costs more
// on our VMs than the packing itself.
void prefault_for_reading(const void* p, size_t bytes) {
#if defined(__linux__) && defined(MADV_POPULATE_READ)
  advise_source_pages(p, bytes, MADV_POPULATE_READ);
#else
  (void)p, (void)bytes;
#endif
}

// After a weight's bytes are staged for the device: its host pages are handed
// back. MADV_PAGEOUT reclaims clean file pages (a mapped checkpoint, re-read
// from the file should the weight be uploaded again) and leaves anonymous ones
// alone where there is no swap: it never discards data, unlike MADV_DONTNEED.
// Without it a 2-3 GB checkpoint stays resident for the whole run.
void release_after_reading(const void* p, size_t bytes) {
#if defined(__linux__) && defined(MADV_PAGEOUT)
  advise_source_pages(p, bytes, MADV_PAGEOUT);
#else
  (void)p, (void)bytes;
#endif
}

// Values of `h` as float32 (a view when they already are).
std::span<const float> as_floats(const HostTensor& h, std::vector<float>& tmp) {
  if (h.dtype == DType::F32) return h.view<float>();
  tmp = h.to_float();
  return tmp;
}

}  // namespace

const char* weight_storage_name(WeightStorage s) { return s == WeightStorage::F16 ? "f16" : "f32"; }

WeightStorage parse_weight_storage(const std::string& name, const Context& ctx) {
  if (name == "f32") return WeightStorage::F32;
  if (name == "f16") {
    if (!ctx.info().f16_texel_buffers)
      throw InvalidSetting("weights", "float16 weight storage: device '" + ctx.info().name +
                                          "' cannot read float16 texel buffers (float32 storage works everywhere)");
    return WeightStorage::F16;
  }
  if (name == "auto") return ctx.info().f16_texel_buffers ? WeightStorage::F16 : WeightStorage::F32;
  throw InvalidSetting("weights", "weight storage must be auto, f32 or f16, got '" + name + "'");
}

DeviceWeights::DeviceWeights(Context& ctx, WeightLookup lookup, WeightStorage storage)
    : ctx_(ctx), lookup_(std::move(lookup)), storage_(storage) {}

DType DeviceWeights::stored_dtype(const Entry& e) const {
  return storage_ == WeightStorage::F16 && e.source->shape.size() >= 2 && is_weight_key(e.key) ? DType::F16 : DType::F32;
}

size_t DeviceWeights::stored_bytes(const Entry& e) const {
  const auto& s = e.source->shape;
  size_t n = size_t(e.source->numel());
  if (e.layout == WeightLayout::Linear) n = size_t(ops::linear_packed_size(s[0], s[1]));
  if (e.layout == WeightLayout::Conv2d) n = size_t(ops::conv2d_packed_size(s[0], s[1], s[2], s[3]));
  return n * dtype_size(stored_dtype(e));
}

size_t DeviceWeights::device_bytes(const Entry& e) const {
  return (stored_bytes(e) + kAlign - 1) / kAlign * kAlign;
}

void DeviceWeights::stage(const Entry& e, std::byte* dst) const {
  const HostTensor& h = *e.source;
  const bool half = stored_dtype(e) == DType::F16;
  std::vector<float> tmp;
  if (e.layout == WeightLayout::Linear) {
    const int64_t N = h.shape[0], K = h.shape[1];
    if (half && h.dtype == DType::F16) {
      ops::pack_linear_weight_into(h.view<uint16_t>().data(), N, K, reinterpret_cast<uint16_t*>(dst));
    } else if (!half) {
      ops::pack_linear_weight_into(as_floats(h, tmp).data(), N, K, reinterpret_cast<float*>(dst));
    } else {
      ops::pack_linear_weight_to_f16(as_floats(h, tmp).data(), N, K, reinterpret_cast<uint16_t*>(dst));
    }
    return;
  }
  if (e.layout == WeightLayout::Conv2d) {
    const int64_t O = h.shape[0], C = h.shape[1], KH = h.shape[2], KW = h.shape[3];
    if (half && h.dtype == DType::F16) {
      ops::pack_conv2d_weight_into(h.view<uint16_t>().data(), O, C, KH, KW, reinterpret_cast<uint16_t*>(dst));
    } else if (!half) {
      ops::pack_conv2d_weight_into(as_floats(h, tmp).data(), O, C, KH, KW, reinterpret_cast<float*>(dst));
    } else {
      ops::pack_conv2d_weight_to_f16(as_floats(h, tmp).data(), O, C, KH, KW, reinterpret_cast<uint16_t*>(dst));
    }
    return;
  }
  if (half && h.dtype == DType::F16) {
    std::memcpy(dst, h.data, h.nbytes);
  } else if (!half) {
    auto f = as_floats(h, tmp);
    std::memcpy(dst, f.data(), f.size() * 4);
  } else {
    auto f = as_floats(h, tmp);
    floats_to_halves(f.data(), reinterpret_cast<uint16_t*>(dst), f.size());
  }
}

void DeviceWeights::add(const std::vector<WeightSpec>& specs) {
  for (const WeightSpec& spec : specs) {
    if (group_of_.count(spec.name)) throw Error("weight '" + spec.name + "' is listed twice");
    const HostTensor& h = lookup_(spec.name);
    if (h.shape != spec.shape)
      throw Error("checkpoint tensor '" + spec.name + "' has shape " + h.shape_str() + ", the architecture needs " +
                  shape_string(spec.shape));
    if (h.dtype != DType::F32 && h.dtype != DType::F16 && h.dtype != DType::BF16 && h.dtype != DType::F64)
      throw Error("checkpoint tensor '" + spec.name + "' has dtype " + dtype_name(h.dtype) + "; floats are needed");
    const size_t rank = spec.layout == WeightLayout::Linear ? 2 : spec.layout == WeightLayout::Conv2d ? 4 : h.shape.size();
    if (h.shape.size() != rank)
      throw Error("weight '" + spec.name + "' of shape " + h.shape_str() + " cannot take the " +
                  weight_layout_name(spec.layout) + " layout");
    Group& g = groups_[spec.stage];
    g.tensors.push_back({spec.name, &h, spec.layout});
    g.bytes += device_bytes(g.tensors.back());
    group_of_[spec.name] = spec.stage;
  }
}

void DeviceWeights::make_resident(const Entry& e, const std::shared_ptr<Buffer>& buf, size_t offset) {
  const auto& s = e.source->shape;
  DeviceTensor t;
  t.buffer = buf;
  t.offset = offset;
  t.dtype = stored_dtype(e);
  switch (e.layout) {
    case WeightLayout::Linear:
      t.shape = {(s[1] + 3) / 4, ops::linear_packed_columns(s[0]), 4};
      resident_linear_[e.key] = ops::PackedLinearWeight{std::move(t), s[0], s[1]};
      break;
    case WeightLayout::Conv2d:
      t.shape = ops::conv2d_packed_shape(s[0], s[1], s[2], s[3]);
      resident_conv_[e.key] = ops::PackedConv2dWeight{std::move(t), s[0], s[1], s[2], s[3]};
      break;
    case WeightLayout::Plain:
      t.shape = s;
      resident_[e.key] = std::move(t);
      break;
  }
}

void DeviceWeights::upload(const std::string& name, Group& g) {
  const auto t0 = std::chrono::steady_clock::now();
  size_t i = 0;
  try {
    while (i < g.tensors.size()) {
      size_t j = i, size = 0;
      while (j < g.tensors.size()) {
        size_t b = device_bytes(g.tensors[j]);
        if (j > i && size + b > kChunk) break;
        size += b;
        ++j;
      }
      auto buf = Buffer::create(ctx_, size, name + " weights");
      g.buffers.push_back(buf);
      // Packed and converted straight into mapped memory where the device
      // memory is host-visible (one pass), else through a reused staging copy.
      std::byte* dst = buf->mapped_data();
      if (!dst) {
        if (staging_.size() < size) staging_.resize(size);
        dst = staging_.data();
      }
      // Packing, conversion and the first touch of the destination pages
      // (page faults dominate on our VMs) are spread over the cores: each
      // tensor goes to its own range, in parallel.
      std::vector<size_t> offsets;
      for (size_t k = i, off = 0; k < j; ++k) {
        offsets.push_back(off);
        off += device_bytes(g.tensors[k]);
      }
      std::atomic<size_t> next{i};
      std::exception_ptr failure;
      std::mutex failure_mutex;
      auto work = [&] {
        for (size_t k; (k = next.fetch_add(1)) < j;) {
          const Entry& e = g.tensors[k];
          try {
            std::byte* at = dst + offsets[k - i];
            prefault_for_reading(e.source->data, e.source->nbytes);
            stage(e, at);
            release_after_reading(e.source->data, e.source->nbytes);
            const size_t used = stored_bytes(e), padded = device_bytes(e);
            std::memset(at + used, 0, padded - used);
          } catch (...) {
            std::lock_guard<std::mutex> lock(failure_mutex);
            if (!failure) failure = std::current_exception();
          }
        }
      };
      run_on_threads(std::clamp(std::thread::hardware_concurrency(), 1u, 8u), work);
      if (failure) std::rethrow_exception(failure);
      for (size_t k = i; k < j; ++k) make_resident(g.tensors[k], buf, offsets[k - i]);
      if (!buf->mapped_data()) buf->upload(dst, size, 0);
      i = j;
    }
  } catch (const OutOfDeviceMemory& e) {
    evict(name, g);
    std::string hint = storage_ == WeightStorage::F32 ? "float16 weights or a smaller batch" : "a smaller batch or image size";
    throw OutOfDeviceMemory("stage '" + name + "' needs " + format_whole_mib(g.bytes) + " of weights (" + weight_storage_name(storage_) +
                ") on the device, " + format_whole_mib(ctx_.allocated_bytes()) + " of " + format_whole_mib(ctx_.heap_budget()) +
                " in use: " + e.what() + " (" + hint + " would need less)");
  } catch (...) {
    evict(name, g);  // nothing half-resident
    throw;
  }
  g.resident = true;
  ++uploads_;
  upload_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  lru_.push_back(name);
}

void DeviceWeights::evict(const std::string& name, Group& g) {
  for (const Entry& e : g.tensors) {
    resident_.erase(e.key);
    resident_linear_.erase(e.key);
    resident_conv_.erase(e.key);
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

bool DeviceWeights::evict_lru_except(const std::vector<std::string>& keep) {
  for (const std::string& name : lru_) {
    if (std::find(keep.begin(), keep.end(), name) != keep.end()) continue;
    std::string victim = name;  // evict() edits lru_
    evict(victim, groups_[victim]);
    return true;
  }
  return false;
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

const ops::PackedConv2dWeight& DeviceWeights::conv2d(const std::string& key) const {
  auto it = resident_conv_.find(key);
  if (it != resident_conv_.end()) return it->second;
  auto g = group_of_.find(key);
  if (g == group_of_.end()) throw Error("weight '" + key + "' is not part of the architecture");
  throw Error("conv2d weight '" + key + "' of stage '" + g->second + "' is not resident on the device");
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
