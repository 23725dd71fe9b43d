#pragma once
// DTU MVS scans. Cameras come from either
//  - Cameras/XXXXXXXX_cam.txt (the MVSNet layout): "extrinsic" followed by the
//    4x4 world-to-camera matrix, "intrinsic" followed by the 3x3 K (a depth
//    range line may follow); the image is named "XXXXXXXX" (MVSNet's
//    images/XXXXXXXX.jpg, matched by stem); or
//  - the dataset's calibration matrices, Calibration/cal18/pos_XXX.txt (also
//    accepted directly in Cameras/): a 3x4 projection P = K [R | t], split by
//    an RQ decomposition into K (positive diagonal) and the world-to-camera
//    pose [R | t]; the image is named "rect_XXX" (and a prediction's
//    Rectified names rect_XXX_L_r5000 are matched to it, see image_matching.h).
// The reference cloud is STL/stlSSS_total.ply (or Points/stl/stlSSS_total.ply),
// millimetres like the cameras.
#include <string>

#include "pipeline/evaluation/posed_images.h"

namespace r3 {

// True when `dir` has a Cameras/ (or Calibration/cal18/) folder of camera files.
bool is_dtu_scan(const std::string& dir);

// Throws r3::Error naming the file and line for short rows, non-numbers, NaN,
// a missing "extrinsic"/"intrinsic" block, a non-rigid rotation, a last
// extrinsic row that is not 0 0 0 1, or a projection whose 3x3 part is singular;
// and when no camera file is found.
PosedImageSet read_dtu(const std::string& dir);

// The STL reference cloud of the scan: the one stl*_total.ply in STL/ or
// Points/stl/ (empty when there is none); r3::Error when there are several.
std::string dtu_reference_cloud(const std::string& dir);

// Writes an MVSNet-style camera file (tests).
void write_dtu_cam_txt(const std::string& path, const Rigid3d& cam_from_world, const Eigen::Matrix3d& K);

}  // namespace r3
