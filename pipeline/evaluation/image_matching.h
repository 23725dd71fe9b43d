#pragma once
// Pairs a prediction's cameras with the ground truth's by image name: the file
// name's stem (directories and the last extension dropped), case-insensitive,
// so "IMG_0001.JPG" in a COLMAP model matches "img_0001.png" in ours. DTU's
// rectified names rect_XXX_L_rNNNN (one per lighting) match rect_XXX.
//
// Which images are evaluated: when the prediction lists its inputs (our output
// folder), the ground-truth images among those inputs; otherwise every
// ground-truth image. An evaluated image the prediction has no pose for
// (missing, or listed without one) is a failure in every metric; both kinds
// are counted and named, never dropped.
#include <string>
#include <vector>

#include "pipeline/evaluation/posed_images.h"

namespace r3 {

std::string image_match_key(const std::string& name);

struct MatchedImages {
  std::vector<std::string> names;     // evaluated images, ground-truth spelling, ground-truth order
  std::vector<size_t> gt_index;       // into the ground truth's images
  std::vector<Rigid3d> gt_cam_from_world, pred_cam_from_world;
  std::vector<bool> pred_valid;       // false: a failure (missing or without a pose)
  std::vector<std::string> missing;   // evaluated, not in the prediction at all
  std::vector<std::string> failed;    // evaluated, in the prediction without a pose
  std::vector<std::string> unmatched_gt;    // ground-truth images outside the prediction's inputs
  std::vector<std::string> unmatched_pred;  // prediction images with no ground truth
  size_t num_valid() const;
};

// Throws r3::Error when two images of one side have the same key (naming both
// and the side's path) or when no image is evaluated.
MatchedImages match_images(const PosedImageSet& pred, const PosedImageSet& gt);

}  // namespace r3
