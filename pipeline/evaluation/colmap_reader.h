#pragma once
// COLMAP sparse model reader (text and binary), used by tests to read back
// what export_colmap wrote, and by tools that take a COLMAP model as input.
// Every count is checked against the bytes left, so a corrupt file gives an
// r3::Error naming the file instead of a huge allocation.
#include <string>

#include "pipeline/export/colmap_model.h"

namespace r3 {

ColmapModel read_colmap_text(const std::string& dir);
ColmapModel read_colmap_binary(const std::string& dir);
// Binary if dir/cameras.bin exists, else text.
ColmapModel read_colmap(const std::string& dir);

}  // namespace r3
