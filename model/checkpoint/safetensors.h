#pragma once
// safetensors: 8-byte little-endian header length, a JSON header naming each
// tensor's dtype, shape and [begin, end) byte range, then the raw data. Files
// are memory-mapped; every header field is validated before any byte is used.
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
// written in the given order.
void write_safetensors(const std::string& path,
                       const std::vector<std::pair<std::string, HostTensor>>& tensors,
                       const std::map<std::string, std::string>& metadata = {});

}  // namespace r3
