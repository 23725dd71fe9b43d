#pragma once
// A read-only memory map of a whole file. Checkpoint tensors are views into
// it, so a 2 GB checkpoint costs address space, not resident memory, until
// its pages are read.
#include <cstddef>
#include <memory>
#include <string>

namespace r3 {

struct FileMap {
  const std::byte* data = nullptr;
  size_t size = 0;
  ~FileMap();
  FileMap() = default;
  FileMap(const FileMap&) = delete;
  FileMap& operator=(const FileMap&) = delete;
};

// Throws r3::Error naming the path when it cannot be opened or mapped, or is
// not a regular file. An empty file maps to {nullptr, 0}.
std::shared_ptr<const FileMap> map_file(const std::string& path);

}  // namespace r3
