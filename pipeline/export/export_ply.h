#pragma once
// Binary little-endian PLY point cloud: float x,y,z, uchar red,green,blue and,
// optionally, float confidence (the raw confidence of the source pixel).
#include <string>

#include "pipeline/geometry/point_cloud.h"

namespace r3 {

// Writes `cloud` to `path` (overwrites). Throws r3::Error naming the path on I/O failure.
void write_ply(const std::string& path, const PointCloud& cloud, bool with_confidence = false);

// Reads a binary little-endian PLY vertex list with float (or double, read as
// float: reference scans) x,y,z, optional
// uchar red,green,blue and optional float confidence (other vertex properties
// of fixed size are skipped). image_index / pixel_index are left empty.
// Throws r3::Error on anything else (ASCII, faces before vertices, truncated file).
PointCloud read_ply(const std::string& path);

}  // namespace r3
