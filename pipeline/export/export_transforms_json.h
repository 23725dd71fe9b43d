#pragma once
// transforms.json in the layout nerfstudio, gsplat and instant-ngp read:
// {
//   "camera_model": "OPENCV", "fl_x", "fl_y", "cx", "cy", "w", "h", "k1": 0, "k2": 0, "p1": 0, "p2": 0,
//                                   (shared at the top when every frame has the same intrinsics, else per frame)
//   "frames": [ { "file_path": "images/<name>", "transform_matrix": [[4] x 4], ... } ],
//   "ply_file_path": "points.ply"   (only when given: the splatting initialisation)
// }
// - transform_matrix is camera-to-world with OpenGL camera axes (x right, y up,
//   z back): world_from_opengl_cam (pipeline/geometry/opengl_camera.h). The world
//   frame is the reconstruction's (that of points.ply), unchanged.
// - cx, cy are in their convention, pixel centres at +0.5 (nerfstudio's rays go
//   through pixel index + 0.5, as in COLMAP): ours + 0.5. Intrinsics are at the
//   resolution of the images in images/ (the processed images).
#include <span>
#include <string>

#include "pipeline/geometry/camera.h"

namespace r3 {

// `images[i].name` is the file name under `image_folder` (relative to the
// transforms.json). Throws r3::Error naming the path on I/O failure.
void write_transforms_json(const std::string& path, std::span<const RegisteredImage> images,
                           const std::string& image_folder, const std::string& ply_file_path);

}  // namespace r3
