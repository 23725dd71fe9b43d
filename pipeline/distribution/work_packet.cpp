#include "pipeline/distribution/work_packet.h"

#include <cstring>

#include "core/error.h"

namespace r3 {
namespace {

constexpr char kMagic[8] = {'R', '3', 'P', 'A', 'C', 'K', 'E', 'T'};
constexpr uint32_t kVersion = 1;
constexpr uint8_t kFloats = 1, kInts = 2;

// Appends to a buffer sized up front (one allocation for the whole packet).
struct Writer {
  std::vector<uint8_t>& out;
  size_t at = 0;
  void bytes(const void* p, size_t n) {
    if (n) std::memcpy(out.data() + at, p, n);
    at += n;
  }
  template <class T>
  void put(const T& v) {
    bytes(&v, sizeof v);
  }
};

struct Reader {
  std::span<const uint8_t> bytes;
  size_t at = 0;
  const std::string& source;
  void need(size_t n, const std::string& what) const {
    if (bytes.size() - at < n)
      throw Error(source + ": work packet cut short in " + what + " (" + std::to_string(bytes.size()) + " bytes)");
  }
  template <class T>
  T get(const std::string& what) {
    need(sizeof(T), what);
    T v;
    std::memcpy(&v, bytes.data() + at, sizeof v);
    at += sizeof v;
    return v;
  }
};

}  // namespace

void WorkPacket::add_floats(const std::string& name, int64_t image, std::span<const float> values) {
  entries.push_back({name, image, std::vector<float>(values.begin(), values.end()), {}});
}

void WorkPacket::add_ints(const std::string& name, int64_t image, std::span<const int32_t> values) {
  entries.push_back({name, image, {}, std::vector<int32_t>(values.begin(), values.end())});
}

bool WorkPacket::contains(const std::string& name, int64_t image) const {
  for (const auto& e : entries)
    if (e.name == name && e.image == image) return true;
  return false;
}

const PacketEntry& WorkPacket::at(const std::string& name, int64_t image) const {
  for (const auto& e : entries)
    if (e.name == name && e.image == image) return e;
  throw Error("work packet has no " + name + (image >= 0 ? " of image " + std::to_string(image) : std::string()));
}

size_t WorkPacket::payload_bytes() const {
  size_t n = 0;
  for (const auto& e : entries) n += e.floats.size() * sizeof(float) + e.ints.size() * sizeof(int32_t);
  return n;
}

std::vector<uint8_t> encode_packet(const WorkPacket& p) {
  size_t total = sizeof kMagic + sizeof(uint32_t) + sizeof(uint64_t);
  for (const auto& e : p.entries) {
    if (!e.floats.empty() && !e.ints.empty()) throw Error("work packet entry " + e.name + " holds floats and ints");
    total += sizeof(uint32_t) + e.name.size() + sizeof(int64_t) + 1 + sizeof(uint64_t) + 4 * (e.floats.size() + e.ints.size());
  }
  std::vector<uint8_t> out(total);
  Writer w{out};
  w.bytes(kMagic, sizeof kMagic);
  w.put(kVersion);
  w.put(uint64_t(p.entries.size()));
  for (const auto& e : p.entries) {
    w.put(uint32_t(e.name.size()));
    w.bytes(e.name.data(), e.name.size());
    w.put(e.image);
    const bool ints = !e.ints.empty();
    w.put(ints ? kInts : kFloats);
    w.put(uint64_t(ints ? e.ints.size() : e.floats.size()));
    if (ints)
      w.bytes(e.ints.data(), e.ints.size() * 4);
    else
      w.bytes(e.floats.data(), e.floats.size() * 4);
  }
  return out;
}

WorkPacket decode_packet(std::span<const uint8_t> bytes, const std::string& source) {
  Reader r{bytes, 0, source};
  r.need(sizeof kMagic, "its header");
  if (std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0) throw Error(source + ": not a regist3r-vk work packet");
  r.at = sizeof kMagic;
  const auto version = r.get<uint32_t>("its header");
  if (version != kVersion)
    throw Error(source + ": work packet version " + std::to_string(version) + ", this build reads version " +
                std::to_string(kVersion));
  const auto count = r.get<uint64_t>("its header");
  WorkPacket p;
  for (uint64_t i = 0; i < count; ++i) {
    const std::string where = "entry " + std::to_string(i);
    const auto name_len = r.get<uint32_t>(where);
    if (name_len > 256) throw Error(source + ": work packet " + where + " has a garbled name");
    r.need(name_len, where);
    PacketEntry e;
    e.name.assign(reinterpret_cast<const char*>(bytes.data() + r.at), name_len);
    r.at += name_len;
    e.image = r.get<int64_t>(e.name);
    const auto kind = r.get<uint8_t>(e.name);
    const auto n = r.get<uint64_t>(e.name);
    if (kind != kFloats && kind != kInts) throw Error(source + ": work packet entry " + e.name + " has a garbled type");
    if (n > (bytes.size() - r.at) / 4) throw Error(source + ": work packet cut short in " + e.name);
    if (kind == kFloats) {
      e.floats.resize(n);
      std::memcpy(e.floats.data(), bytes.data() + r.at, n * 4);
    } else {
      e.ints.resize(n);
      std::memcpy(e.ints.data(), bytes.data() + r.at, n * 4);
    }
    r.at += n * 4;
    p.entries.push_back(std::move(e));
  }
  if (r.at != bytes.size())
    throw Error(source + ": work packet has " + std::to_string(bytes.size() - r.at) + " bytes after its last entry");
  return p;
}

}  // namespace r3
