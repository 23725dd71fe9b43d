#pragma once
// Keyframe world pointmaps made elsewhere (--keyframe-pointmaps FILE): another
// model, or the scene.safetensors of an earlier run. The file is a safetensors
// file with
//   pts3d [M,H,W,3]  world pointmaps (one world for all of them)
//   conf  [M,H,W]    confidences (>= 0; Regist3R's are >= 1)
//   focal [1]        optional: the focal length in pixels at H x W
// and metadata "images": a JSON list of the M image names (file names), in
// the order of the tensors; extra images are ignored.
#include <optional>
#include <string>
#include <vector>

namespace r3 {

struct KeyframePointmaps {
  std::vector<std::vector<float>> pts3d;  // per keyframe (in the order asked) [H*W*3]
  std::vector<std::vector<float>> conf;   // [H*W]
  std::optional<double> focal_px;         // the file's focal, if it has one (as stored: an earlier run's may be 0 or NaN)
};

// Reads the pointmaps of the images `keyframe_names` at `width` x `height`.
// Throws InvalidSetting of "keyframe_pointmaps" naming the file and what is
// wrong: unreadable, no "images" list, a missing tensor, the keyframes that
// are missing (all named), a shape other than [M,H,W,3] / [M,H,W] with M the
// listed names, a keyframe with non-finite points or confidences (named
// with the count) or negative confidences, or a focal that is not one value.
KeyframePointmaps read_keyframe_pointmaps(const std::string& file, const std::vector<std::string>& keyframe_names,
                                          int width, int height);

}  // namespace r3
