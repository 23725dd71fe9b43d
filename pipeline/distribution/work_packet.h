#pragma once
// What crosses between workers of a distributed registration (MPI ranks): a
// list of named, per-image arrays (pointmaps, confidences, images, encoder
// features) and small integer tables (parents, node lists), in one buffer
// with a self-describing header, so a message that arrives cut or garbled is
// an error naming the entry, never a wrong result.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace r3 {

struct PacketEntry {
  std::string name;          // "pts3d", "conf_in", "image", "features", "parent", ...
  int64_t image = -1;        // the image it belongs to; -1: not per image
  std::vector<float> floats; // exactly one of floats / ints is used
  std::vector<int32_t> ints;
  bool operator==(const PacketEntry&) const = default;
};

struct WorkPacket {
  std::vector<PacketEntry> entries;

  void add_floats(const std::string& name, int64_t image, std::span<const float> values);
  void add_ints(const std::string& name, int64_t image, std::span<const int32_t> values);
  // The entry called `name` for `image`; throws r3::Error naming both when absent.
  const PacketEntry& at(const std::string& name, int64_t image = -1) const;
  bool contains(const std::string& name, int64_t image = -1) const;
  size_t payload_bytes() const;  // of the values alone
};

// The buffer sent over the wire, and back. decode_packet throws r3::Error
// (naming `source`, e.g. "rank 1") on a cut, garbled or foreign buffer.
std::vector<uint8_t> encode_packet(const WorkPacket& p);
WorkPacket decode_packet(std::span<const uint8_t> bytes, const std::string& source);

}  // namespace r3
