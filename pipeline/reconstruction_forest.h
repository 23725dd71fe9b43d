#pragma once
// The hierarchical keyframe forest of Regist3R's large-scale reconstruction
// (paper appendix): keyframes get world pointmaps first (a first-level
// reconstruction of the keyframes alone, the usual bootstrap for a single
// keyframe, or a file made elsewhere), then every other image is registered
// down the tree of the forest (registration_forest.h) it hangs from.
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/large_scene/keyframe_pointmaps.h"
#include "pipeline/pointmap_registrar.h"
#include "pipeline/reconstruction.h"

namespace r3 {

// The keyframes options name (options.keyframes or options.keyframe_list),
// as image indices; empty when neither is set. With options.keyframe_pointmaps
// also reads and checks that file (`pointmaps`), and that a focal is known
// (options.focal_px, else a positive focal in the file). Done before any
// network work; throws InvalidSetting of keyframes, keyframe_list,
// keyframe_pointmaps or focal_px.
std::vector<int> choose_keyframes(const std::vector<PreprocessedImage>& images, const ReconstructionOptions& options,
                                  std::optional<KeyframePointmaps>* pointmaps = nullptr);

struct KeyframeForest {
  RegistrationForest forest;         // over all images, rooted at the keyframes
  RegistrationForest keyframe_tree;  // over the keyframes alone; no roots when there was none
  int world_image = -1;              // the camera frame of the world; -1: the file's world
  std::string source;                // "keyframe tree", "bootstrap" or "file"
};

// Stages "keyframe tree" (the first-level tree over the keyframes' affinity)
// and "forest", then the registrar's stages. `given`: the keyframes' pointmaps
// from a file, in the order of `keyframes` (their feedback confidences are the
// aware c/(1+c) of theirs, or ones with the constant feedback).
KeyframeForest register_keyframe_forest(const Eigen::MatrixXd& affinity, const std::vector<int>& keyframes,
                                        const KeyframePointmaps* given, const ReconstructionOptions& options,
                                        PointmapRegistrar& registrar, RegisteredPointmaps& maps, Progress& progress);

}  // namespace r3
