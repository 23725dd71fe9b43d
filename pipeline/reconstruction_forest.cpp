#include "pipeline/reconstruction_forest.h"

#include <cmath>
#include <sstream>

#include "core/invalid_setting.h"

#include "model/architecture/pointmap_normalization.h"
#include "pipeline/large_scene/keyframes.h"

namespace r3 {
namespace {

// A tree over `ids` (local index j is image ids[j]) as a forest over all n
// images, children order and levels kept.
RegistrationForest subset_forest(const RegistrationTree& tree, const std::vector<int>& ids, int n) {
  RegistrationForest f;
  f.roots = {ids[size_t(tree.root)]};
  f.parent.assign(size_t(n), -1);
  f.depth.assign(size_t(n), -1);
  f.tree_root.assign(size_t(n), -1);
  f.children.assign(size_t(n), {});
  for (size_t j = 0; j < ids.size(); ++j) {
    const int i = ids[j];
    f.parent[size_t(i)] = tree.parent[j] < 0 ? -1 : ids[size_t(tree.parent[j])];
    f.depth[size_t(i)] = tree.depth[j];
    f.tree_root[size_t(i)] = f.roots[0];
    for (int c : tree.children[j]) f.children[size_t(i)].push_back(ids[size_t(c)]);
  }
  for (const auto& level : tree.levels) {
    f.levels.emplace_back();
    for (int j : level) f.levels.back().push_back(ids[size_t(j)]);
  }
  return f;
}

}  // namespace

std::vector<int> choose_keyframes(const std::vector<PreprocessedImage>& images, const ReconstructionOptions& opt,
                                  std::optional<KeyframePointmaps>* pointmaps) {
  std::vector<int> keyframes;
  if (opt.keyframes) {
    keyframes = equidistant_keyframes(*opt.keyframes, int(images.size()));
  } else if (!opt.keyframe_list.empty()) {
    std::vector<std::string> names;
    for (const auto& im : images) names.push_back(im.name);
    keyframes = read_keyframe_list(opt.keyframe_list, names);
  }
  if (pointmaps && !opt.keyframe_pointmaps.empty() && !keyframes.empty()) {
    std::vector<std::string> names;
    for (int k : keyframes) names.push_back(images[size_t(k)].name);
    *pointmaps = read_keyframe_pointmaps(opt.keyframe_pointmaps, names, images[0].width, images[0].height);
    // The file's world is no camera of ours, so the focal must come from the
    // options or the file; refused here, before any network work.
    const auto& file_focal = (*pointmaps)->focal_px;
    if (!opt.focal_px && !file_focal)
      throw InvalidSetting("focal_px", "keyframe pointmaps " + opt.keyframe_pointmaps +
                                           " have no focal and no image's camera frame is their world: give the focal "
                                           "length");
    if (!opt.focal_px && !(*file_focal > 0 && std::isfinite(*file_focal))) {
      std::ostringstream os;
      os << *file_focal;
      throw InvalidSetting("focal_px", "the focal of the keyframe pointmaps " + opt.keyframe_pointmaps + " is " +
                                           os.str() + " px, not a positive number: give the focal length");
    }
  }
  return keyframes;
}

KeyframeForest register_keyframe_forest(const Eigen::MatrixXd& affinity, const std::vector<int>& keyframes,
                                        const KeyframePointmaps* given, const ReconstructionOptions& opt,
                                        PointmapRegistrar& registrar, RegisteredPointmaps& maps, Progress& progress) {
  const int n = int(affinity.rows());
  KeyframeForest kf;
  progress.begin("forest");
  kf.forest = build_registration_forest(affinity, keyframes, opt.tree, opt.compress, distance_precision(opt));
  progress.end();

  if (given) {
    kf.source = "file";
    for (size_t j = 0; j < keyframes.size(); ++j) {
      const size_t k = size_t(keyframes[j]);
      if (maps.has(k)) continue;  // a resumed run's
      std::vector<float> conf_in = opt.conf_feedback == ConfFeedback::Aware
                                       ? confidence_feedback(given->conf[j])
                                       : std::vector<float>(given->conf[j].size(), 1.0f);
      maps.set(k, given->pts3d[j], given->conf[j], std::move(conf_in));
    }
  } else if (keyframes.size() == 1) {
    // No keyframe tree: the usual bootstrap, as the plain run does its root.
    kf.source = "bootstrap";
    kf.world_image = keyframes[0];
    registrar.bootstrap(keyframes[0], bootstrap_partner(kf.forest, keyframes[0]), maps);
  } else {
    // The first level: the keyframes alone through the same pipeline.
    kf.source = "keyframe tree";
    progress.begin("keyframe tree");
    Eigen::MatrixXd sub(Eigen::Index(keyframes.size()), Eigen::Index(keyframes.size()));
    for (size_t a = 0; a < keyframes.size(); ++a)
      for (size_t b = 0; b < keyframes.size(); ++b) sub(Eigen::Index(a), Eigen::Index(b)) = affinity(keyframes[a], keyframes[b]);
    kf.keyframe_tree =
        subset_forest(build_registration_tree(sub, opt.tree, opt.compress, -1, distance_precision(opt)), keyframes, n);
    progress.end();
    kf.world_image = kf.keyframe_tree.roots[0];
    registrar.bootstrap(kf.world_image, bootstrap_partner(kf.keyframe_tree, kf.world_image), maps);
    registrar.register_down(kf.keyframe_tree, maps);
  }
  registrar.register_down(kf.forest, maps);
  return kf;
}

}  // namespace r3
