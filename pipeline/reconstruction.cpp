#include "pipeline/reconstruction.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>

#include "model/architecture/flops.h"
#include "model/architecture/weight_schema.h"
#include "pipeline/geometry/focal.h"
#include "pipeline/geometry/point_cloud.h"
#include "pipeline/pointmap_registrar.h"
#include "pipeline/reconstruction_ensemble.h"
#include "pipeline/reconstruction_forest.h"
#include "pipeline/reconstruction_steps.h"
#include "runtime/context.h"

namespace r3 {
namespace {

// A number as a person would write it (6, 0.5, -1e-07), for messages.
std::string number_text(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

}  // namespace

ConfFeedback parse_conf_feedback(const std::string& name) {
  if (name == "aware") return ConfFeedback::Aware;
  if (name == "constant") return ConfFeedback::Constant;
  throw InvalidSetting("conf_feedback", "confidence feedback must be aware or constant, got '" + name + "'");
}

const char* conf_feedback_name(ConfFeedback f) { return f == ConfFeedback::Aware ? "aware" : "constant"; }

void ReconstructionOptions::check() const {
  if (size != 512 && size != 224) throw InvalidSetting("size", "image size " + std::to_string(size) + " must be 512 or 224");
  if (compress < 0)
    throw InvalidSetting("compress", "tree compression passes " + std::to_string(compress) + " must be >= 0");
  if (batch && *batch < 1) throw InvalidSetting("batch", "batch size " + std::to_string(*batch) + " must be >= 1");
  if (std::isnan(min_conf)) throw InvalidSetting("min_conf", "the PnP confidence threshold is not a number");
  if (focal_px && !(*focal_px > 0))
    throw InvalidSetting("focal_px", "focal length " + number_text(*focal_px) + " px must be positive");
  if (keyframes && *keyframes < 1)
    throw InvalidSetting("keyframes", "keyframe count " + std::to_string(*keyframes) + " must be >= 1");
  if (keyframes && !keyframe_list.empty())
    throw InvalidSetting("keyframe_list", "keyframes are given both as a count and as the list " + keyframe_list);
  const bool with_keyframes = keyframes || !keyframe_list.empty();
  if (!keyframe_pointmaps.empty() && !with_keyframes)
    throw InvalidSetting("keyframe_pointmaps", "keyframe pointmaps " + keyframe_pointmaps +
                                                   " need keyframes (a count or a list)");
  if (with_keyframes && root >= 0)
    throw InvalidSetting("root", "a root image cannot be given with keyframes: the keyframes root the forest");
  if (ensemble && *ensemble < 1)
    throw InvalidSetting("ensemble", "ensemble size " + std::to_string(*ensemble) + " must be >= 1");
  if (ensemble && with_keyframes)
    throw InvalidSetting("ensemble", "the ensemble and keyframes cannot be combined (an ensemble of forests is not "
                                     "implemented)");
  if (ensemble && root >= 0)
    throw InvalidSetting("root", "a root image cannot be given with an ensemble: the ensemble picks its roots");
  if (ensemble_iterations < 1)
    throw InvalidSetting("ensemble_iterations",
                         "ensemble iteration cap " + std::to_string(ensemble_iterations) + " must be >= 1");
}

RegistrationForest registration_forest(const Reconstruction& rec) {
  return rec.forest.parent.empty() ? forest_from_tree(rec.tree) : rec.forest;
}

int world_frame_image(const Reconstruction& rec) {
  if (rec.world_image >= 0) return rec.world_image;
  return rec.forest.parent.empty() ? rec.tree.root : -1;
}

void check_compatible_networks(const ModelDescription& d, const ModelDescription& r) {
  if (d.enc_embed_dim != r.enc_embed_dim || d.enc_depth != r.enc_depth || d.patch_size != r.patch_size)
    throw Error("model sizes do not match: DUSt3R encoder " + std::to_string(d.enc_depth) + "x" +
                std::to_string(d.enc_embed_dim) + " (patch " + std::to_string(d.patch_size) + "), Regist3R encoder " +
                std::to_string(r.enc_depth) + "x" + std::to_string(r.enc_embed_dim) + " (patch " +
                std::to_string(r.patch_size) + ")");
}

PointmapView pointmap_view(const Reconstruction& rec, size_t i, bool with_colours) {
  const PreprocessedImage& im = rec.images[i];
  PointmapView v;
  v.width = im.width;
  v.height = im.height;
  v.xyz_world = rec.pts3d[i];
  v.conf = rec.conf[i];
  if (with_colours) {
    if (im.rgb.type() != CV_8UC3 || !im.rgb.isContinuous() || im.rgb.rows != im.height || im.rgb.cols != im.width)
      throw Error("image " + im.name + ": the processed colours are not a packed " + std::to_string(im.width) + "x" +
                  std::to_string(im.height) + " RGB image");
    v.rgb = std::span<const uint8_t>(im.rgb.data, im.rgb.total() * 3);
  }
  return v;
}

void release_pointmap_view(const Reconstruction& /*rec*/, size_t /*i*/) {
  // The results live on the heap for now: nothing to hand back.
}

std::string batch_shape_class(int width, int height) {
  return "pipeline batch " + std::to_string(width) + "x" + std::to_string(height);
}

bool same_target_encoder(const WeightLookup& a, const WeightLookup& b, const ModelDescription& cfg) {
  for (const WeightSpec& spec : weight_schema_stage(cfg, kStageTargetEncoder)) {
    const HostTensor& x = a(spec.name);
    const HostTensor& y = b(spec.name);
    if (x.dtype != y.dtype || x.shape != y.shape || x.nbytes != y.nbytes || std::memcmp(x.data, y.data, x.nbytes) != 0)
      return false;
  }
  return true;
}

void estimate_cameras(Reconstruction& rec, const ReconstructionOptions& opt, Progress& progress) {
  opt.check();
  const int n = int(rec.images.size());
  const int H = rec.images[0].height, W = rec.images[0].width;
  const int root = world_frame_image(rec);
  // Intrinsics: one focal from the pointmap of the image whose camera frame is the world.
  if (opt.focal_px) {
    rec.focal_px = *opt.focal_px;
    rec.focal_estimated = false;
  } else if (root < 0) {
    throw InvalidSetting("focal_px", "no image's camera frame is the world (the keyframe pointmaps file has none and "
                                     "no focal), so the focal cannot be estimated: give the focal length");
  } else {
    rec.focal_px = estimate_focal_weiszfeld(rec.pts3d[size_t(root)].data(), H, W);
  }

  // Poses.
  progress.begin("PnP", size_t(n));
  std::vector<PointmapView> views;
  for (int i = 0; i < n; ++i) views.push_back(pointmap_view(rec, size_t(i), /*with_colours=*/false));
  PnpOptions po;
  po.min_conf = opt.min_conf;
  rec.poses = solve_pnp_all(views, rec.focal_px, po);
  progress.advance(size_t(n));
  progress.end();
  for (const auto& note : pnp_failure_notes(rec, opt)) progress.note(note.message, note.setting);
}

std::vector<ReconstructionNote> pnp_failure_notes(const Reconstruction& rec, const ReconstructionOptions& opt) {
  constexpr size_t kPerImageNotes = 3, kNamed = 5;
  std::vector<size_t> failed;
  for (size_t i = 0; i < rec.poses.size(); ++i)
    if (!rec.poses[i].ok) failed.push_back(i);
  const size_t n = rec.poses.size(), f = failed.size();
  const bool most = 2 * f > n;
  std::vector<ReconstructionNote> notes;
  if (f == 0) return notes;
  if (f <= kPerImageNotes && !most) {
    for (size_t i : failed) notes.push_back({"PnP failed for " + rec.images[i].name + ": " + rec.poses[i].reason, ""});
    return notes;
  }
  std::string names;
  for (size_t k = 0; k < f && k < kNamed; ++k) names += (k ? ", " : "") + rec.images[failed[k]].name;
  if (f > kNamed) names += " and " + std::to_string(f - kNamed) + " more";
  std::string message = (f == n ? "PnP failed for all " + std::to_string(n) + " images"
                                : "PnP failed for " + std::to_string(f) + " of " + std::to_string(n) + " images") +
                        " (" + names + "; each reason is in the scene metadata, pnp_failed)";
  const PnpResult& first = rec.poses[failed[0]];
  if (!most) {
    notes.push_back({message + "; the first: " + first.reason, ""});
    return notes;
  }
  // The likely cause: the focal, else too few confident pixels, else the first reason.
  if (!std::isfinite(rec.focal_px) || rec.focal_px <= 0) {
    notes.push_back({message + "; likely cause: the focal length " +
                         (rec.focal_estimated ? "estimated from the root pointmap" : "given") + " is " +
                         number_text(rec.focal_px) + " px, give a focal length",
                     "focal_px"});
    return notes;
  }
  const int min_points = PnpOptions{}.min_points;
  std::vector<int> few;
  for (size_t i : failed)
    if (rec.poses[i].num_points < min_points) few.push_back(rec.poses[i].num_points);
  if (2 * few.size() >= f) {
    std::nth_element(few.begin(), few.begin() + std::ptrdiff_t(few.size() / 2), few.end());
    notes.push_back({message + "; likely cause: the confidence threshold min_conf " + number_text(opt.min_conf) +
                         " leaves fewer than " + std::to_string(min_points) + " pixels above it in " +
                         std::to_string(few.size()) + " of them (median " + std::to_string(few[few.size() / 2]) +
                         "), lower the threshold",
                     "min_conf"});
    return notes;
  }
  notes.push_back({message + "; the first: " + first.reason, ""});
  return notes;
}

Reconstruction reconstruct(const std::vector<std::string>& image_paths, Dust3rNetwork& dust3r,
                           Regist3RNetwork* regist3r, const ReconstructionOptions& opt, Progress& progress,
                           RegistrationWorkers* workers) {
  opt.check();
  if (regist3r) check_compatible_networks(dust3r.config(), regist3r->config());
  Reconstruction rec;
  rec.images = load_reconstruction_images(image_paths, opt, progress, &rec.skipped_images);
  const int n = int(rec.images.size());
  const int H = rec.images[0].height, W = rec.images[0].width;
  rec.batch = choose_batch(opt, dust3r.context(), W, H);
  // Keyframes (and their pointmaps from a file) are checked before any network work.
  std::optional<KeyframePointmaps> given_keyframe_maps;
  const std::vector<int> keyframes = choose_keyframes(rec.images, opt, &given_keyframe_maps);
  if (opt.ensemble && *opt.ensemble > n)
    throw InvalidSetting("ensemble", "ensemble size " + std::to_string(*opt.ensemble) + " must be between 1 and the " +
                                         std::to_string(n) + " images");
  ReconstructionOptions camera_options = opt;
  if (given_keyframe_maps && !opt.focal_px && given_keyframe_maps->focal_px) {
    camera_options.focal_px = given_keyframe_maps->focal_px;  // the file's world has no camera of ours
  }
  try {
    const EncodedImages encoded = encode_images(dust3r, rec.images, rec.batch, progress);
    if (opt.affinity_source) {
      std::vector<std::string> loaded;
      for (const auto& im : rec.images) loaded.push_back(im.path);
      rec.affinity = opt.affinity_source(loaded, progress);
      if (rec.affinity.rows() != n || rec.affinity.cols() != n)
        throw Error("the affinity source gave a " + std::to_string(rec.affinity.rows()) + "x" +
                    std::to_string(rec.affinity.cols()) + " matrix for " + std::to_string(n) + " images");
    } else {
      rec.affinity = image_affinity(encoded, int(dust3r.config().enc_embed_dim), progress);
    }
    NetworkRegistrar registrar(dust3r, regist3r, rec.images, encoded, opt, rec.batch, rec, progress, workers);
    if (opt.ensemble) {
      reconstruct_ensemble(rec, registrar, opt, progress);  // cameras included
      return rec;
    }
    RegisteredPointmaps maps(static_cast<size_t>(n));
    if (!keyframes.empty()) {
      KeyframeForest kf = register_keyframe_forest(rec.affinity, keyframes,
                                                   given_keyframe_maps ? &*given_keyframe_maps : nullptr, opt,
                                                   registrar, maps, progress);
      rec.forest = std::move(kf.forest);
      rec.keyframe_tree = std::move(kf.keyframe_tree);
      rec.world_image = kf.world_image;
      rec.keyframe_source = kf.source;
    } else {
      rec.tree = choose_tree(rec.affinity, opt, progress);
      rec.forest = forest_from_tree(rec.tree);
      rec.world_image = rec.tree.root;
      registrar.bootstrap(rec.tree.root, bootstrap_partner(rec.forest, rec.tree.root), maps);
      registrar.register_down(rec.forest, maps);
    }
    rec.pts3d = std::move(maps.pts3d);
    rec.conf = std::move(maps.conf);
  } catch (const OutOfDeviceMemory& e) {
    throw ReconstructionOutOfMemory(std::string(e.what()) + "; batch size " + std::to_string(rec.batch) + " of " +
                                        std::to_string(W) + "x" + std::to_string(H) +
                                        " images does not fit in device memory",
                                    rec.batch, opt.size);
  }
  estimate_cameras(rec, camera_options, progress);
  return rec;
}

}  // namespace r3
