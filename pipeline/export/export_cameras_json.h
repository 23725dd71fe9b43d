#pragma once
// cameras.json: one entry per registered image.
// {
//   "convention": {...text...},
//   "images": [ { "name", "width", "height", "fx", "fy", "cx", "cy",
//                 "world_from_cam": [[4 numbers] x 4],      (camera->world, OpenCV camera axes)
//                 "original": { "width", "height", "scale_x", "scale_y", "offset_x", "offset_y" } } ... ]
// }
// Intrinsics are at processed resolution with pixel centres at integers
// (cx = W/2 for the pipeline's cameras); "original" maps processed to
// original pixels as described in camera.h (PixelToOriginal).
#include <string>
#include <vector>

#include "pipeline/geometry/camera.h"

namespace r3 {

void write_cameras_json(const std::string& path, const std::vector<RegisteredImage>& images);
// Reads what write_cameras_json wrote; throws r3::Error naming the file and key.
std::vector<RegisteredImage> read_cameras_json(const std::string& path);

}  // namespace r3
