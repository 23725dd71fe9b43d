#pragma once
// Binary little-endian PLY point cloud: float x,y,z, uchar red,green,blue and,
// optionally, float confidence (the raw confidence of the source pixel).
#include <fstream>
#include <string>

#include "pipeline/geometry/point_cloud.h"

namespace r3 {

// Writes `cloud` to `path` (overwrites). Throws r3::Error naming the path on I/O failure.
void write_ply(const std::string& path, const PointCloud& cloud, bool with_confidence = false);

// The same file written in pieces, for clouds larger than memory: the header
// (which needs the point count) at once, then the points as add() hands them
// over (one image's at a time). close() checks that exactly `count` came and
// that everything reached the disk; any failure throws r3::Error naming the path.
class PlyWriter {
 public:
  PlyWriter(const std::string& path, size_t count, bool with_confidence);
  void add(const PointCloud& points);
  void close();

 private:
  std::string path_;
  size_t count_, written_ = 0;
  bool with_confidence_;
  std::ofstream out_;
  std::vector<char> buf_;
};

// Reads a binary little-endian PLY vertex list with float (or double, read as
// float: reference scans) x,y,z, optional
// uchar red,green,blue and optional float confidence (other vertex properties
// of fixed size are skipped). image_index / pixel_index are left empty.
// Throws r3::Error on anything else (ASCII, faces before vertices, truncated file).
PointCloud read_ply(const std::string& path);

}  // namespace r3
