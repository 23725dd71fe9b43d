#pragma once
// Read-only view of a zip archive as torch.save writes it (PyTorch >= 1.6):
// entries are stored, not compressed, and each storage is 64-byte aligned in
// the file, so a storage is a pointer into the memory map, never a copy.
// Every offset and size in the directory is checked against the file before use.
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <span>
#include <string>

namespace r3 {

struct ZipEntry {
  std::string name;
  uint16_t method = 0;          // 0 = stored, 8 = deflate
  uint32_t crc32 = 0;
  uint64_t compressed_size = 0;
  uint64_t size = 0;
  uint64_t data_offset = 0;     // first byte of the entry's data in the archive
};

class ZipArchive {
 public:
  static ZipArchive open(const std::string& path);
  // The same checks on bytes already in memory (`owner` keeps them alive).
  static ZipArchive parse(const std::string& path, std::shared_ptr<const void> owner, const std::byte* bytes,
                          size_t size);

  const std::string& path() const { return path_; }
  const std::map<std::string, ZipEntry>& entries() const { return entries_; }
  const ZipEntry* find(const std::string& name) const;
  // The bytes of a stored entry, inside the mapping. Throws naming the entry
  // if it is compressed. `verify_crc` reads every byte (use it for small entries).
  std::span<const std::byte> stored_data(const ZipEntry& e, bool verify_crc = false) const;
  const std::shared_ptr<const void>& owner() const { return owner_; }

 private:
  std::string path_;
  std::shared_ptr<const void> owner_;
  const std::byte* bytes_ = nullptr;
  size_t size_ = 0;
  std::map<std::string, ZipEntry> entries_;
};

uint32_t crc32(std::span<const std::byte> data, uint32_t crc = 0);

}  // namespace r3
