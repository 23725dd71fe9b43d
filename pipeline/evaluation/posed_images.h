#pragma once
// A set of named camera poses as an evaluation reads it, from a prediction or
// a ground truth, whatever its file format: the common currency of the
// readers (COLMAP, cameras.json, 7-Scenes, DTU, our output folder) and of
// the matching by image name.
#include <string>
#include <vector>

#include "pipeline/geometry/camera.h"

namespace r3 {

struct PosedImage {
  std::string name;             // the image's file name as the source spells it ("frame-000010.color.png")
  Rigid3d cam_from_world;       // world-to-camera extrinsic (meaningless when !valid)
  bool valid = true;            // false: the source lists the image but has no pose for it (e.g. PnP failed)
  std::string depth_path;       // 7-Scenes: its depth map (millimetres, 65535 invalid); empty otherwise
};

struct PosedImageSet {
  std::string path;             // what was read (a file or folder), for messages
  std::string format;           // "reconstruct", "colmap-text", "colmap-binary", "cameras-json", "7scenes", "dtu"
  std::vector<PosedImage> images;
  // True when the source also names the images it was given but could not pose
  // (our output folder: scene.safetensors lists every input image): then the
  // images it names are exactly the ones it was asked to reconstruct.
  bool lists_inputs = false;
};

// Throws r3::Error "<where>: ..." when `r` is not a rotation: entries not
// finite, |R^T R - I| (max entry) above 1e-4, or det(R) < 0.
void check_rotation(const Eigen::Matrix3d& r, const std::string& where);

}  // namespace r3
