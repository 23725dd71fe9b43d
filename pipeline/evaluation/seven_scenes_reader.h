#pragma once
// Microsoft 7-Scenes sequences (seq-XX/): frame-XXXXXX.color.png,
// frame-XXXXXX.pose.txt (4x4 camera-to-world, metres) and
// frame-XXXXXX.depth.png (16-bit millimetres, 65535 = invalid).
// The images are named by their colour file, "frame-XXXXXX.color.png".
// The reference cloud is the back-projection of the depth maps with the
// dataset's nominal depth intrinsics, fx = fy = 585, cx = 320, cy = 240
// (640x480; pixel (col u, row v) at (u, v), integer centres).
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/evaluation/posed_images.h"

namespace r3 {

inline constexpr double kSevenScenesFocal = 585.0, kSevenScenesCx = 320.0, kSevenScenesCy = 240.0;
inline constexpr int kSevenScenesWidth = 640, kSevenScenesHeight = 480;
inline constexpr uint16_t kSevenScenesInvalidDepth = 65535;

// True when `dir` holds at least one frame-*.pose.txt.
bool is_seven_scenes_sequence(const std::string& dir);

// Every frame-*.pose.txt of `dir`, in name order. Throws r3::Error naming the
// file and line for a short or long row, a non-number or non-finite value, a
// last row that is not 0 0 0 1, or a rotation that is not one (check_rotation);
// and when the folder has no pose file.
PosedImageSet read_seven_scenes(const std::string& dir);

// Writes one frame's pose file as the dataset does (tests, conversions).
void write_seven_scenes_pose(const std::string& path, const Rigid3d& world_from_cam);

// World points of the frames' depth maps (valid depths only), every
// `pixel_stride`-th pixel along each axis. Throws r3::Error naming the depth
// file when it is missing, unreadable, not a single-channel 16-bit image, or
// not 640x480; frames that are not valid are skipped.
std::vector<Eigen::Vector3f> seven_scenes_depth_cloud(std::span<const PosedImage> frames, int pixel_stride = 1);

}  // namespace r3
