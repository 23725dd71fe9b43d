#pragma once
// safetensors: 8-byte little-endian header length, a JSON header naming each
// tensor's dtype, shape and [begin, end) byte range, then the raw data. Files
// are memory-mapped; every header field is validated before any byte is used.
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "core/host_tensor.h"

namespace r3 {

struct SafetensorsFile {
  std::string path;
  std::map<std::string, HostTensor> tensors;     // views into the mapping
  std::map<std::string, std::string> metadata;   // "__metadata__"

  // Throws r3::Error naming the file and the offending key.
  static SafetensorsFile open(const std::string& path);
  // The same checks on bytes already in memory (`owner` keeps them alive;
  // `path` only names them in messages). Used by open() and the fuzz tests.
  static SafetensorsFile parse(const std::string& path, std::shared_ptr<const void> owner,
                               const std::byte* bytes, size_t size);
  const HostTensor& at(const std::string& name) const;  // throws naming the missing key
  bool has(const std::string& name) const { return tensors.count(name) != 0; }
};

// Writes `path` atomically (a temporary file renamed at the end). Tensors are
// written in the given order. For small files: every tensor is in memory.
void write_safetensors(const std::string& path,
                       const std::vector<std::pair<std::string, HostTensor>>& tensors,
                       const std::map<std::string, std::string>& metadata = {});

// A tensor whose bytes are produced while the file is written, so that a file
// larger than memory (a reconstruction's pointmaps) needs one chunk at a time:
// the header is made from the dtypes and shapes, then `write` is called once and
// hands `sink` the tensor's bytes in order, in chunks of any size.
using SafetensorsSink = std::function<void(const void* bytes, size_t size)>;
struct StreamedTensor {
  std::string name;
  DType dtype = DType::F32;
  std::vector<int64_t> shape;
  std::function<void(const SafetensorsSink& sink)> write;
};

// The same file as write_safetensors (atomic, same header, tensors in the given
// order). Throws r3::Error naming the file when it cannot be written (disk
// full), and naming the tensor when `write` hands over more or fewer bytes than
// its shape holds; nothing is left at `path` then.
void write_safetensors_streamed(const std::string& path, const std::vector<StreamedTensor>& tensors,
                                const std::map<std::string, std::string>& metadata = {});

}  // namespace r3
