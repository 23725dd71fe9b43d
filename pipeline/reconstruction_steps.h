#pragma once
// The steps reconstruct() runs, each on its own with explicit inputs and
// outputs, so other drivers (several trees, ensembles) can recombine them:
//   load_reconstruction_images -> choose_batch -> encode_images -> image_affinity
//   -> choose_tree -> bootstrap_root -> register_with_regist3r (or
//   register_with_dust3r_dagger) -> estimate_cameras (reconstruction.h).
// Each step opens and closes its own progress stage(s).
#include <string>
#include <vector>

#include <Eigen/Core>

#include "model/architecture/flops.h"
#include "model/networks.h"
#include "pipeline/geometry/registration_forest.h"
#include "pipeline/geometry/registration_tree.h"
#include "pipeline/image/preprocess.h"
#include "pipeline/progress.h"
#include "pipeline/reconstruction.h"

namespace r3 {

// The images, preprocessed at options.size; all must come out the same size
// (the consistent shape guarantees it). Throws on none or on mixed sizes.
// Files that cannot be used (BadImage) are all named in one InvalidSetting of
// skip_bad_images, or with options.skip_bad_images left out with a note and
// listed in `skipped`.
std::vector<PreprocessedImage> load_reconstruction_images(const std::vector<std::string>& image_paths,
                                                          const ReconstructionOptions& options, Progress& progress,
                                                          std::vector<SkippedImage>* skipped = nullptr);

// Images per network call for WxH images: options.batch, else the batch
// `regist3r tune` measured on this device, else 8.
int choose_batch(const ReconstructionOptions& options, Context& ctx, int width, int height);

// Every image encoded once by the DUSt3R encoder.
struct EncodedImages {
  int width = 0, height = 0;                // pixels of one image
  TokenGrid grid;                           // of one image
  std::vector<DeviceTensor> features;       // per image [N, enc_dim], views into the batch outputs
  std::vector<std::vector<float>> host;     // the same on the host (affinity, baseline batches)
};

// Encodes the images `batch` at a time (one encoder pass per batch: per-row
// ops and per-image attention give the same numbers as one at a time).
EncodedImages encode_images(Dust3rNetwork& dust3r, const std::vector<PreprocessedImage>& images, int batch,
                            Progress& progress);

// The normdist affinity of the encoded images.
Eigen::MatrixXd image_affinity(const EncodedImages& encoded, int enc_dim, Progress& progress);

// The arithmetic of the distances 1 - affinity, as the official code has it for
// the affinity in use: float64 for ASMK scores (an affinity source), else float32.
DistancePrecision distance_precision(const ReconstructionOptions& options);

// The registration tree of options.tree, options.compress and options.root
// (InvalidSetting of root when it is not an image index).
RegistrationTree choose_tree(const Eigen::MatrixXd& affinity, const ReconstructionOptions& options,
                             Progress& progress);

// Per image, filled as images are registered: world pointmap, raw confidence
// and the confidence channel fed to Regist3R when the image is a parent.
struct RegisteredPointmaps {
  std::vector<std::vector<float>> pts3d;     // [H*W*3], world = root camera frame
  std::vector<std::vector<float>> conf;      // [H*W]
  std::vector<std::vector<float>> conf_in;   // [H*W]
  explicit RegisteredPointmaps(size_t n) : pts3d(n), conf(n), conf_in(n) {}
};

// DUSt3R on (root, partner): the root's pointmap defines the world. The
// partner is the root's first child (the root itself when it has none; see
// bootstrap_partner). Adds the work the official code spends re-encoding both
// images to `flops_saved`.
void bootstrap_root(Dust3rNetwork& dust3r, const EncodedImages& encoded, int root, int partner,
                    const StageFlops& flops, RegisteredPointmaps& maps, double& flops_saved, Progress& progress);
// The root's first child, the root itself when it has none (the official demo
// pairs a single image with itself).
int bootstrap_partner(const RegistrationForest& forest, int root);

// Regist3R registration down every tree of `forest` (its roots' pointmaps
// set), breadth-first by depth over all the trees together in batches of
// `batch`: each parent's reference side is computed once for all its children; with
// options.shared_target_encoder the DUSt3R features are the targets'.
// Returns how many images Regist3R's own target encoder encoded (0 when the
// DUSt3R features were reused).
int register_with_regist3r(Regist3RNetwork& regist3r, const std::vector<PreprocessedImage>& images,
                            const EncodedImages& encoded, const RegistrationForest& forest,
                            const ReconstructionOptions& options, int batch, const StageFlops& flops,
                            RegisteredPointmaps& maps, double& flops_saved, Progress& progress);

// The registrations `levels` asks for: the nodes below level 0.
size_t registrations_in(const std::vector<std::vector<int>>& levels);

// The loop of register_with_regist3r over some of the nodes, for a worker of a
// distributed registration (distributed_registration.h): levels[d] (d >= 1)
// lists the nodes to register at depth d, each registered from parent[v],
// whose pointmap and fed-back confidence must be in `maps` before its level.
// `features_on_this_device`: encoded.features live on net's device; otherwise
// (another device, another rank) the shared target features are uploaded from
// encoded.host. Advances `progress` per image; returns the target encodings.
int register_levels(Regist3RNetwork& net, const std::vector<PreprocessedImage>& images, const EncodedImages& encoded,
                    bool features_on_this_device, const std::vector<int>& parent,
                    const std::vector<std::vector<int>>& levels, const ReconstructionOptions& options, int batch,
                    const StageFlops& flops, RegisteredPointmaps& maps, double& flops_saved, Progress& progress);

// The DUSt3R-dagger baseline (infer-then-align): DUSt3R on (parent, child),
// then the confidence-weighted similarity taking the parent's DUSt3R pointmap
// onto its world pointmap, applied to the child. A level's pairs in batches.
void register_with_dust3r_dagger(Dust3rNetwork& dust3r, const EncodedImages& encoded, const RegistrationForest& forest,
                                 int batch, RegisteredPointmaps& maps, Progress& progress);

}  // namespace r3
