#include "model/checkpoint/pth_zip.h"

#include <array>
#include <cstring>

#include "core/error.h"
#include "model/checkpoint/file_map.h"

namespace r3 {
namespace {

constexpr uint32_t kLocalHeader = 0x04034b50, kCentralHeader = 0x02014b50, kEndOfDir = 0x06054b50,
                   kZip64EndOfDir = 0x06064b50, kZip64Locator = 0x07064b50;

// Little-endian reads that never leave [bytes, bytes + size).
struct Reader {
  const std::byte* bytes;
  size_t size;
  const std::string& path;
  void need(uint64_t off, uint64_t n, const char* what) const {
    if (off > size || n > size - off)
      throw Error(path + ": zip " + what + " at offset " + std::to_string(off) + " runs past the end of the file (" +
                  std::to_string(size) + " bytes)");
  }
  uint64_t le(uint64_t off, int n) const {
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; --i) v = v << 8 | uint64_t(bytes[off + i]);
    return v;
  }
  uint16_t u16(uint64_t off) const { return uint16_t(le(off, 2)); }
  uint32_t u32(uint64_t off) const { return uint32_t(le(off, 4)); }
  uint64_t u64(uint64_t off) const { return le(off, 8); }
};

}  // namespace

uint32_t crc32(std::span<const std::byte> data, uint32_t crc) {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = c & 1 ? 0xedb88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  crc = ~crc;
  for (std::byte b : data) crc = table[(crc ^ uint32_t(b)) & 0xff] ^ (crc >> 8);
  return ~crc;
}

ZipArchive ZipArchive::open(const std::string& path) {
  auto map = map_file(path);
  return parse(path, map, map->data, map->size);
}

ZipArchive ZipArchive::parse(const std::string& path, std::shared_ptr<const void> owner, const std::byte* bytes,
                             size_t size) {
  Reader r{bytes, size, path};
  if (size < 22) throw Error(path + ": not a zip archive (too short for an end-of-directory record)");
  // The end-of-central-directory record sits in the last 22 + 65535 bytes.
  uint64_t eocd = UINT64_MAX;
  const uint64_t lowest = size > 22 + 65535 ? size - 22 - 65535 : 0;
  for (uint64_t off = size - 22;; --off) {
    if (r.u32(off) == kEndOfDir && off + 22 + r.u16(off + 20) == size) { eocd = off; break; }
    if (off == lowest) break;
  }
  if (eocd == UINT64_MAX) {
    for (uint64_t off = size - 22;; --off) {  // tolerate trailing garbage after a comment-less record
      if (r.u32(off) == kEndOfDir) { eocd = off; break; }
      if (off == lowest) break;
    }
  }
  if (eocd == UINT64_MAX)
    throw Error(path + ": not a zip archive, or truncated (no end-of-central-directory record)");
  uint64_t count = r.u16(eocd + 10), dir_size = r.u32(eocd + 12), dir_offset = r.u32(eocd + 16);
  if (count == 0xffff || dir_size == 0xffffffffu || dir_offset == 0xffffffffu) {
    // zip64: a locator just before the record points to the zip64 end-of-directory record.
    if (eocd < 20 || r.u32(eocd - 20) != kZip64Locator)
      throw Error(path + ": zip64 archive without a zip64 end-of-directory locator");
    uint64_t z = r.u64(eocd - 20 + 8);
    r.need(z, 56, "zip64 end-of-directory record");
    if (r.u32(z) != kZip64EndOfDir) throw Error(path + ": zip64 end-of-directory record has a bad signature");
    count = r.u64(z + 32);
    dir_size = r.u64(z + 40);
    dir_offset = r.u64(z + 48);
  }
  r.need(dir_offset, dir_size, "central directory");
  if (dir_offset + dir_size > eocd) throw Error(path + ": zip central directory overlaps its end record");
  if (count > dir_size / 46)
    throw Error(path + ": zip directory claims " + std::to_string(count) + " entries in " +
                std::to_string(dir_size) + " bytes");

  ZipArchive a;
  a.path_ = path;
  a.owner_ = std::move(owner);
  a.bytes_ = bytes;
  a.size_ = size;
  uint64_t p = dir_offset;
  const uint64_t dir_end = dir_offset + dir_size;
  for (uint64_t i = 0; i < count; ++i) {
    if (p + 46 > dir_end || r.u32(p) != kCentralHeader)
      throw Error(path + ": zip central directory entry " + std::to_string(i) + " is malformed");
    ZipEntry e;
    const uint16_t flags = r.u16(p + 8);
    e.method = r.u16(p + 10);
    e.crc32 = r.u32(p + 16);
    e.compressed_size = r.u32(p + 20);
    e.size = r.u32(p + 24);
    const uint64_t name_len = r.u16(p + 28), extra_len = r.u16(p + 30), comment_len = r.u16(p + 32);
    uint64_t local = r.u32(p + 42);
    if (p + 46 + name_len + extra_len + comment_len > dir_end)
      throw Error(path + ": zip central directory entry " + std::to_string(i) + " runs past the directory");
    e.name.assign(reinterpret_cast<const char*>(bytes + p + 46), name_len);
    if (flags & 1) throw Error(path + ": zip entry '" + e.name + "' is encrypted");
    // zip64 extended information: only the fields that are saturated are present, in this order.
    for (uint64_t x = p + 46 + name_len, xe = x + extra_len; x + 4 <= xe;) {
      const uint16_t id = r.u16(x), len = r.u16(x + 2);
      if (x + 4 + len > xe) throw Error(path + ": zip entry '" + e.name + "' has a malformed extra field");
      if (id == 1) {
        uint64_t f = x + 4, fe = f + len;
        auto take = [&](uint64_t& v) {
          if (v != 0xffffffffu) return;
          if (f + 8 > fe) throw Error(path + ": zip entry '" + e.name + "' has a short zip64 field");
          v = r.u64(f);
          f += 8;
        };
        take(e.size);
        take(e.compressed_size);
        take(local);
      }
      x += 4 + len;
    }
    // The local header repeats name and extra field with its own lengths (torch pads the extra field for alignment).
    r.need(local, 30, "local header");
    if (r.u32(local) != kLocalHeader)
      throw Error(path + ": zip entry '" + e.name + "' points at offset " + std::to_string(local) +
                  ", which is not a local header (wrong directory?)");
    const uint64_t lname = r.u16(local + 26), lextra = r.u16(local + 28);
    e.data_offset = local + 30 + lname + lextra;
    r.need(e.data_offset, e.compressed_size, ("data of entry '" + e.name + "'").c_str());
    if (e.data_offset + e.compressed_size > dir_offset)
      throw Error(path + ": zip entry '" + e.name + "' overlaps the central directory");
    if (e.method == 0 && e.compressed_size != e.size)
      throw Error(path + ": stored zip entry '" + e.name + "' has different sizes (" +
                  std::to_string(e.compressed_size) + " and " + std::to_string(e.size) + ")");
    if (a.entries_.count(e.name)) throw Error(path + ": zip entry '" + e.name + "' appears twice");
    p += 46 + name_len + extra_len + comment_len;
    a.entries_.emplace(e.name, std::move(e));
  }
  return a;
}

const ZipEntry* ZipArchive::find(const std::string& name) const {
  auto it = entries_.find(name);
  return it == entries_.end() ? nullptr : &it->second;
}

std::span<const std::byte> ZipArchive::stored_data(const ZipEntry& e, bool verify_crc) const {
  if (e.method != 0)
    throw Error(path_ + ": zip entry '" + e.name + "' is compressed (method " + std::to_string(e.method) +
                "); only stored entries, as torch.save writes them, are supported");
  std::span<const std::byte> data(bytes_ + e.data_offset, size_t(e.size));
  if (verify_crc && crc32(data) != e.crc32) throw Error(path_ + ": zip entry '" + e.name + "' fails its CRC check");
  return data;
}

}  // namespace r3
