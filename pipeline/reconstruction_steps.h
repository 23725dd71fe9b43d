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
#include "pipeline/run/image_records.h"

namespace r3 {

// The images, preprocessed at options.size; all must come out the same size
// (the consistent shape guarantees it). Throws on none or on mixed sizes.
// Files that cannot be used (BadImage) are all named in one InvalidSetting of
// skip_bad_images, or with options.skip_bad_images left out with a note and
// listed in `skipped`. With `pixel_store` (a file path), each image's colours
// move into that memory-mapped file as it is loaded (rgb becomes a view into
// it, the network input copy is dropped): host memory then holds no pixels;
// the store is returned in `*opened_store`.
std::vector<PreprocessedImage> load_reconstruction_images(const std::vector<std::string>& image_paths,
                                                          const ReconstructionOptions& options, Progress& progress,
                                                          std::vector<SkippedImage>* skipped = nullptr,
                                                          const std::string& pixel_store = "",
                                                          std::shared_ptr<ImageResultStore>* opened_store = nullptr);

// The network input [3, H, W] of a processed image: its chw copy, or made from
// its colours when that was dropped (the same numbers).
std::vector<float> network_input(const PreprocessedImage& image);

// Images per network call for WxH images: options.batch, else the batch
// `regist3r tune` measured on this device, else 8.
int choose_batch(const ReconstructionOptions& options, Context& ctx, int width, int height);

// Every image encoded once by the DUSt3R encoder.
struct EncodedImages {
  int width = 0, height = 0;                // pixels of one image
  TokenGrid grid;                           // of one image
  int64_t channels = 0;                     // enc_dim
  // Per image [N * enc_dim] on the host (or in the run's result store),
  // uploaded where a network needs them.
  ImageRecords features;
  // An image's features are released once it is registered as a target (no
  // later step reads them: a single registration of every image).
  bool release_registered = false;
  // The store the images' colours are views into (load_reconstruction_images),
  // or null: the pages of an image are handed back once its network input is made.
  std::shared_ptr<ImageResultStore> pixel_store;
  // Image i's features on `ctx` as one [N, enc_dim] tensor.
  DeviceTensor upload(Context& ctx, int i) const;
};

// Encodes the images `batch` at a time (one encoder pass per batch: per-row
// ops and per-image attention give the same numbers as one at a time) into
// `features`: a heap ImageRecords of the image count, or a store's field whose
// complete records (an interrupted run's) are kept and not encoded again.
// `pixel_store`: the store the images' colours are views into, if any.
EncodedImages encode_images(Dust3rNetwork& dust3r, const std::vector<PreprocessedImage>& images, int batch,
                            Progress& progress, ImageRecords features = {},
                            std::shared_ptr<ImageResultStore> pixel_store = nullptr);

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
// and the confidence channel fed to Regist3R when the image is a parent. On
// the heap, or in a run's result store (persisted as each one is set).
struct RegisteredPointmaps {
  ImageRecords pts3d;     // [H*W*3], world = root camera frame
  ImageRecords conf;      // [H*W]
  ImageRecords conf_in;   // [H*W] (unset by the DUSt3R-dagger baseline)
  explicit RegisteredPointmaps(size_t n) : pts3d(n), conf(n), conf_in(n) {}
  // The fields pts3d, conf and conf_in of `store`.
  explicit RegisteredPointmaps(const std::shared_ptr<ImageResultStore>& store)
      : pts3d(store, "pts3d"), conf(store, "conf"), conf_in(store, "conf_in") {}
  // Image i is registered: its pointmap is set, and the pointmap is set last,
  // so in a store an interrupted run never counts a half-written image.
  bool has(size_t i) const { return pts3d.has(i); }
  // Sets image i (conf_in may be empty: the baseline feeds nothing back).
  void set(size_t i, std::vector<float> pts3d_world, std::vector<float> raw_conf, std::vector<float> feedback_conf);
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
                            EncodedImages& encoded, const RegistrationForest& forest,
                            const ReconstructionOptions& options, int batch, const StageFlops& flops,
                            RegisteredPointmaps& maps, double& flops_saved, Progress& progress);

// The registrations `levels` asks for: the nodes below level 0.
size_t registrations_in(const std::vector<std::vector<int>>& levels);

// The loop of register_with_regist3r over some of the nodes, for a worker of a
// distributed registration (distributed_registration.h): levels[d] (d >= 1)
// lists the nodes to register at depth d, each registered from parent[v],
// whose pointmap and fed-back confidence must be in `maps` before its level.
// Nodes already in `maps` (a resumed run) are not registered again. The
// shared target features are uploaded from encoded.features. Advances
// `progress` per image; returns the target encodings.
int register_levels(Regist3RNetwork& net, const std::vector<PreprocessedImage>& images, EncodedImages& encoded,
                    const std::vector<int>& parent,
                    const std::vector<std::vector<int>>& levels, const ReconstructionOptions& options, int batch,
                    const StageFlops& flops, RegisteredPointmaps& maps, double& flops_saved, Progress& progress);

// The DUSt3R-dagger baseline (infer-then-align): DUSt3R on (parent, child),
// then the confidence-weighted similarity taking the parent's DUSt3R pointmap
// onto its world pointmap, applied to the child. A level's pairs in batches.
void register_with_dust3r_dagger(Dust3rNetwork& dust3r, const EncodedImages& encoded, const RegistrationForest& forest,
                                 int batch, RegisteredPointmaps& maps, Progress& progress);

}  // namespace r3
