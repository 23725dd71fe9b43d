#pragma once
// The Regist3R reconstruction: unordered images in,
// world pointmaps, one focal and a pose per image out.
//   1. preprocess (PIL-exact load_images, consistent shape);
//   2. encode every image once with the DUSt3R encoder; normdist affinity;
//   3. registration tree (MST/SPT, depth compression);
//   4. DUSt3R on (root, first child): the root's pointmap defines the world;
//   5. breadth-first registration by depth in batches, each parent's reference
//      side computed once for all its children (or the DUSt3R-dagger baseline:
//      infer-then-align with a weighted similarity);
//   6. focal from the root pointmap (Weiszfeld) unless given;
//   7. PnP (SQPnP + RANSAC) for every image.
// Large scenes (paper appendix; reconstruction_forest.h, reconstruction_ensemble.h):
// with keyframes, steps 3-5 become a first-level reconstruction of the
// keyframes (or their pointmaps from a file) and a forest of trees rooted at
// them; with an ensemble, steps 3-7 run from K roots and the poses are fused.
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/invalid_setting.h"
#include "model/networks.h"
#include "pipeline/geometry/pnp.h"
#include "pipeline/geometry/point_cloud.h"
#include "pipeline/geometry/registration_forest.h"
#include "pipeline/geometry/registration_tree.h"
#include "pipeline/image/preprocess.h"
#include "pipeline/progress.h"
#include "pipeline/run/image_records.h"

namespace r3 {

struct RegistrationWorkers;  // distributed_registration.h

enum class ConfFeedback { Aware, Constant };

// "aware" or "constant"; anything else is an InvalidSetting of conf_feedback.
ConfFeedback parse_conf_feedback(const std::string& name);
const char* conf_feedback_name(ConfFeedback f);

struct ReconstructionOptions {
  int size = 512;                  // 512 or 224 (load_images modes)
  bool consistent_shape = true;
  TreeType tree = TreeType::MST;
  int compress = 0;                // depth compression passes
  int root = -1;                   // negative: argmax of the affinity's column sums
  // Images per encoder pass, reference sides and registrations per batch;
  // unset: the tuning table's measured batch for the image size, else 8.
  std::optional<int> batch;
  ConfFeedback conf_feedback = ConfFeedback::Aware;
  std::optional<double> focal_px;  // at the processed resolution
  double min_conf = 6.0;           // PnP: raw confidence threshold
  // Regist3R's target encoder is bit-identical to DUSt3R's (see
  // same_target_encoder): the features computed for the affinity are reused.
  bool shared_target_encoder = false;
  // Images that cannot be used (truncated, corrupt, not images, too large) are
  // left out and listed (Reconstruction::skipped_images); otherwise they fail
  // the run, all named in one InvalidSetting of skip_bad_images.
  bool skip_bad_images = false;
  // The image affinity. Unset: the official normdist of the DUSt3R encoder
  // features. Set (ASMK retrieval, make_asmk_affinity in
  // pipeline/image_retrieval.h): called with the paths of the loaded images,
  // it returns their [N, N] affinity, and the tree's distances run in float64
  // as the official code runs them for ASMK scores.
  std::function<Eigen::MatrixXd(const std::vector<std::string>& image_paths, Progress& progress)> affinity_source;

  // Hierarchical forest: the keyframe count (equidistant in the input order)
  // or a file naming them; unset and empty: the plain single tree.
  std::optional<int> keyframes;
  std::string keyframe_list;
  // The keyframes' world pointmaps from a file (keyframe_pointmaps.h) instead
  // of a first-level reconstruction of the keyframes.
  std::string keyframe_pointmaps;
  // K-root ensemble: K registrations from the K-medoids of 1 - affinity, the
  // poses fused (pose_ensemble.h); unset: one registration.
  std::optional<int> ensemble;
  uint64_t ensemble_seed = 0;      // K-medoids' random start
  int ensemble_iterations = 100;   // cap on the alternations

  // Where the per-image results live (a run's DIR.partial folder): the images'
  // colours, encoder features and registered pointmaps go into memory-mapped
  // files there, so host memory does not grow with the image count, and the
  // affinity is kept beside them. What an interrupted run left there (the
  // caller checked it belongs to this run: run_manifest.h) is continued.
  // Empty: everything on the heap.
  std::string results_folder;

  // Throws InvalidSetting naming the first setting whose value cannot work
  // (the root's range needs the image count and is checked when it is known).
  void check() const;
};

// What the K-root ensemble did (reconstruction_ensemble.h).
struct EnsembleSummary {
  std::vector<int> roots;                  // run k's root (K-medoids; run 0 fixes the world)
  std::vector<std::vector<int>> depth;     // [K][N]: depth of each image in run k's tree
  std::vector<std::vector<char>> posed;    // [K][N]: PnP gave a pose in run k
  std::vector<char> used;                  // [K]: placed in the fusion (a run sharing no posed image is left out)
  std::vector<int> pointmap_run;           // [N]: the run each output pointmap came from (shallowest used one)
  int iterations = 0;                      // alternations kept
  bool converged = false;                  // stopped by the tolerance, not the cap
  double initial_objective = 0, objective = 0;
};

struct Reconstruction {
  std::vector<PreprocessedImage> images;
  std::vector<SkippedImage> skipped_images;  // left out (options.skip_bad_images), in input order
  Eigen::MatrixXd affinity;
  // The single tree of a plain run; with an ensemble, run 0's tree; with
  // keyframes unused (root -1): see `forest`.
  RegistrationTree tree;
  // What each image was registered from: the plain tree (one root), the
  // keyframe forest (roots: the keyframes), or with an ensemble the parents in
  // the run each pointmap came from (roots: the ensemble's roots). Empty when
  // a caller set only `tree` (registration_forest(rec) then uses the tree).
  RegistrationForest forest;
  // The image whose camera frame is the world and whose pointmap gives the
  // focal: the tree's root, the keyframe tree's root, a single keyframe, run 0's
  // root; -1 when the keyframe pointmaps came from a file (their world).
  // Unset (-1) with an empty `forest`: tree.root.
  int world_image = -1;
  // With keyframes made here: the first-level tree over the keyframes (image
  // indices; a forest of one tree over the keyframes alone); no roots when
  // there was none (one keyframe, or keyframe pointmaps from a file).
  RegistrationForest keyframe_tree;
  std::string keyframe_source;            // "", "keyframe tree", "bootstrap" or "file"
  std::optional<EnsembleSummary> ensemble;
  ImageRecords pts3d;                     // per image [H*W*3], world = root camera frame
  ImageRecords conf;                      // per image [H*W], raw confidence (>= 1)
  // With options.results_folder: the memory-mapped file the images' colours
  // live in (field "rgb", by image; images[i].rgb are views into it), kept
  // open as long as the reconstruction (pts3d and conf hold their own store).
  std::shared_ptr<ImageResultStore> pixel_store;
  double focal_px = 0;
  bool focal_estimated = true;
  std::vector<PnpResult> poses;
  bool shared_target_encoder = false;     // Regist3R's target encoder == DUSt3R's (features reused)
  int regist3r_target_encodings = 0;      // images Regist3R's own target encoder encoded (0 when reused)
  double flops_saved = 0;                 // by encoding once and reusing reference sides
  int batch = 0;                          // the batch size used
};

// Out of device memory during reconstruct(): the message names the batch size
// and image size that did not fit; the fields let a front end suggest smaller ones.
class ReconstructionOutOfMemory : public OutOfDeviceMemory {
 public:
  ReconstructionOutOfMemory(const std::string& what, int batch, int size)
      : OutOfDeviceMemory(what), batch(batch), size(size) {}
  int batch;  // images per network call
  int size;   // ReconstructionOptions::size
};

// rec.forest, or the forest of rec.tree when a caller set only the tree.
RegistrationForest registration_forest(const Reconstruction& rec);
// The image whose camera frame is the world (rec.world_image, else tree.root
// when only the tree is set); -1 when the world came from a file.
int world_frame_image(const Reconstruction& rec);

// Tuning-table key of the measured batch size for WxH images (`regist3r tune`).
std::string batch_shape_class(int width, int height);

// `regist3r` may be null: the DUSt3R-dagger baseline registers every image.
// Checks `options` and the two networks first; throws r3::Error with a
// one-line reason on bad input (InvalidSetting for a bad setting), and
// ReconstructionOutOfMemory when the device runs out of memory.
// `workers`, when given, spreads the registration over several devices and MPI
// ranks (distributed_registration.h; its devices[0] must be `regist3r`).
Reconstruction reconstruct(const std::vector<std::string>& image_paths, Dust3rNetwork& dust3r,
                           Regist3RNetwork* regist3r, const ReconstructionOptions& options, Progress& progress,
                           RegistrationWorkers* workers = nullptr);

// Steps 6 and 7 on predicted pointmaps (rec.images, tree, pts3d, conf set):
// the focal (estimated from the root pointmap unless options.focal_px) and a
// PnP pose per image; failures are reported through `progress` and pnp_ok.
void estimate_cameras(Reconstruction& rec, const ReconstructionOptions& options, Progress& progress);

// What estimate_cameras says about PnP failures: nothing when none failed;
// one note per image when a few (at most 3, and not most) failed; otherwise
// one note with the count, some names and, when most failed, the likely cause
// and the setting to change (a focal that came out non-finite or <= 0:
// focal_px; too few pixels above the confidence threshold: min_conf).
// The per-image reasons stay in Reconstruction::poses (and the scene metadata).
struct ReconstructionNote {
  std::string message;
  std::string setting;  // the setting the note points at; empty: none
};
std::vector<ReconstructionNote> pnp_failure_notes(const Reconstruction& rec, const ReconstructionOptions& options);

// Throws unless the two networks' encoders have the same depth, width and patch
// size (Regist3R registers targets against DUSt3R's pointmaps and features).
void check_compatible_networks(const ModelDescription& dust3r, const ModelDescription& regist3r);

// Image i's predicted pointmap and confidence as a view, with the processed
// image's colours when `with_colours` (views into `rec`).
PointmapView pointmap_view(const Reconstruction& rec, size_t i, bool with_colours);
// Image i's records are no longer needed in memory: with a memory-mapped result
// store their pages are handed back. Callers that walk the images one at a time
// (the exports) call it right after finishing with image i's view; a later
// pointmap_view(rec, i, ...) still works (the pages are read in again).
void release_pointmap_view(const Reconstruction& rec, size_t i);

// True when the two checkpoints' target encoders (patch_embed, enc_blocks, enc_norm) are bit-identical.
bool same_target_encoder(const WeightLookup& a, const WeightLookup& b, const ModelDescription& cfg);

}  // namespace r3
