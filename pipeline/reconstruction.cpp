#include "pipeline/reconstruction.h"

#include <algorithm>
#include <cstring>
#include <map>

#include "model/flops.h"
#include "model/pointmap_normalization.h"
#include "model/weight_schema.h"
#include "pipeline/affinity.h"
#include "pipeline/focal.h"
#include "pipeline/image_io.h"
#include "pipeline/point_cloud.h"
#include "pipeline/similarity_alignment.h"
#include "runtime/context.h"

namespace r3 {
namespace {

HostTensor image_tensor(const PreprocessedImage& im) {
  return HostTensor::from_floats({1, 3, im.height, im.width}, im.chw);
}

// Images `ids` (all of one size) as one batch [B, 3, H, W].
HostTensor images_tensor(const std::vector<PreprocessedImage>& images, const std::vector<int>& ids) {
  const auto& first = images[size_t(ids[0])];
  std::vector<float> v;
  v.reserve(ids.size() * first.chw.size());
  for (int i : ids) v.insert(v.end(), images[size_t(i)].chw.begin(), images[size_t(i)].chw.end());
  return HostTensor::from_floats({int64_t(ids.size()), 3, first.height, first.width}, std::move(v));
}

// Values of `per_image` rows of the images `ids`, back to back ([B, ...]).
HostTensor stacked(const std::vector<std::vector<float>>& per_image, const std::vector<int>& ids,
                   std::vector<int64_t> item_shape) {
  std::vector<float> v;
  for (int i : ids) v.insert(v.end(), per_image[size_t(i)].begin(), per_image[size_t(i)].end());
  item_shape.insert(item_shape.begin(), int64_t(ids.size()));
  return HostTensor::from_floats(std::move(item_shape), std::move(v));
}

std::vector<float> sample_values(const HostTensor& t, int64_t b) {
  auto v = t.to_float();
  const int64_t per = t.numel() / t.shape[0];
  return std::vector<float>(v.begin() + b * per, v.begin() + (b + 1) * per);
}

}  // namespace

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
  const int n = int(rec.images.size());
  const int H = rec.images[0].height, W = rec.images[0].width;
  const int root = rec.tree.root;
  // Intrinsics: one focal from the root pointmap.
  if (opt.focal_px) {
    if (!(*opt.focal_px > 0)) throw Error("--focal must be positive");
    rec.focal_px = *opt.focal_px;
    rec.focal_estimated = false;
  } else {
    rec.focal_px = estimate_focal_weiszfeld(rec.pts3d[size_t(root)].data(), H, W);
  }

  // Poses.
  progress.begin("PnP", size_t(n));
  std::vector<PointmapView> views;
  for (int i = 0; i < n; ++i) {
    PointmapView pv;
    pv.width = W;
    pv.height = H;
    pv.xyz_world = rec.pts3d[size_t(i)];
    pv.conf = rec.conf[size_t(i)];
    views.push_back(pv);
  }
  PnpOptions po;
  po.min_conf = opt.min_conf;
  rec.poses = solve_pnp_all(views, rec.focal_px, po);
  progress.advance(size_t(n));
  progress.end();
  for (int i = 0; i < n; ++i)
    if (!rec.poses[size_t(i)].ok)
      progress.note("PnP failed for " + rec.images[size_t(i)].name + ": " + rec.poses[size_t(i)].reason);
}

Reconstruction reconstruct(const std::vector<std::string>& image_paths, Dust3rNetwork& dust3r,
                           Regist3RNetwork* regist3r, const ReconstructionOptions& opt, Progress& progress) {
  Reconstruction rec;
  if (opt.batch < 0) throw Error("--batch must be >= 1 (or 0: by measurement), got " + std::to_string(opt.batch));
  if (opt.size != 512 && opt.size != 224) throw Error("--size must be 512 or 224, got " + std::to_string(opt.size));
  const ModelDescription& dcfg = dust3r.config();
  if (regist3r) {
    const ModelDescription& rcfg = regist3r->config();
    if (rcfg.enc_embed_dim != dcfg.enc_embed_dim || rcfg.patch_size != dcfg.patch_size)
      throw Error("the DUSt3R and Regist3R checkpoints differ in encoder width or patch size (" +
                  std::to_string(dcfg.enc_embed_dim) + " vs " + std::to_string(rcfg.enc_embed_dim) + ")");
  }

  // 1. Images.
  progress.begin("load", image_paths.size());
  std::vector<std::string> warnings;
  rec.images = load_images(image_paths, opt.size, opt.consistent_shape, &warnings);
  progress.advance(rec.images.size());
  progress.end();
  for (auto& w : warnings) progress.note(w);
  const int n = int(rec.images.size());
  if (n == 0) throw Error("no images");
  const int H = rec.images[0].height, W = rec.images[0].width;
  for (auto& im : rec.images)
    if (im.height != H || im.width != W)
      throw Error("image " + im.name + " is " + std::to_string(im.width) + "x" + std::to_string(im.height) +
                  " after preprocessing, the first is " + std::to_string(W) + "x" + std::to_string(H) +
                  "; use the consistent shape (the default)");
  const auto grid = dust3r.grid(1, H, W);
  // Images per network call: as given, else measured for this device and size
  // (`regist3r tune`), else 8.
  int batch = opt.batch;
  if (batch == 0) {
    const TunedEntry* e = dust3r.context().tuning().find(batch_shape_class(W, H));
    batch = e ? std::max(1, e->config.get("batch", 8)) : 8;
  }
  rec.batch = batch;
  const int64_t Ce = dcfg.enc_embed_dim;
  const StageFlops fl = stage_flops(dcfg, H, W);

  // 2. Encode every image once (DUSt3R encoder), affinity from the features.
  // In batches of `batch` images: one encoder pass per batch (per-row ops and
  // per-image attention: the same numbers as one image at a time).
  progress.begin("encode", size_t(n));
  std::vector<DeviceTensor> features(static_cast<size_t>(n));
  std::vector<std::vector<float>> host_features(static_cast<size_t>(n));
  const int64_t N = grid.tokens();
  for (int start = 0; start < n; start += batch) {
    const int count = std::min(batch, n - start);
    std::vector<int> ids(static_cast<size_t>(count));
    for (int k = 0; k < count; ++k) ids[size_t(k)] = start + k;
    auto enc = dust3r.encode(dust3r.upload_image(images_tensor(rec.images, ids), "images"));
    for (int k = 0; k < count; ++k) {
      features[size_t(start + k)] = enc.view(k * N * Ce, {N, Ce});
      host_features[size_t(start + k)] = features[size_t(start + k)].download();
    }
    progress.advance(size_t(count));
  }
  progress.end();
  progress.begin("affinity");
  rec.affinity = normdist_affinity(host_features, int(grid.h), int(grid.w), int(Ce));
  progress.end();

  // 3. Tree.
  progress.begin("tree");
  if (opt.root >= n) throw Error("--root " + std::to_string(opt.root) + " out of range: " + std::to_string(n) + " images");
  rec.tree = build_registration_tree(rec.affinity, opt.tree, opt.compress, opt.root);
  progress.end();
  const int root = rec.tree.root;

  // 4. Bootstrap: DUSt3R on (root, first child); the official demo pairs a single image with itself.
  progress.begin("DUSt3R", 1);
  rec.pts3d.assign(size_t(n), {});
  rec.conf.assign(size_t(n), {});
  std::vector<std::vector<float>> conf_in(static_cast<size_t>(n));  // the confidence channel fed to Regist3R
  const int partner = rec.tree.children[size_t(root)].empty() ? root : rec.tree.children[size_t(root)][0];
  {
    // The official bootstrap re-encodes both images.
    rec.flops_saved += 2 * fl.target_encoder;
    auto out = dust3r.forward_encoded(features[size_t(root)], features[size_t(partner)], grid);
    rec.pts3d[size_t(root)] = out.at("pts3d_1").to_float();
    rec.conf[size_t(root)] = out.at("conf_1").to_float();
    conf_in[size_t(root)].assign(size_t(H * W), 1.0f);  // the root's confidence input is all ones
  }
  progress.advance();
  progress.end();

  // 5. Registration, breadth-first by depth.
  const size_t to_register = size_t(n - 1);
  if (regist3r) {
    dust3r.release_device_memory();  // Regist3R's stages need the heap
    progress.begin("Regist3R", to_register);
    Regist3RNetwork& net = *regist3r;
    std::map<int, ReferenceSide> sides;      // parent -> its reference side
    std::map<int, int> children_left;        // parent -> children not yet registered
    std::vector<DeviceTensor> reg_features(static_cast<size_t>(n));
    auto target_features = [&](int i) -> const DeviceTensor& {
      if (opt.shared_target_encoder) return features[size_t(i)];
      if (!reg_features[size_t(i)].valid())
        reg_features[size_t(i)] = net.encode(net.upload_image(image_tensor(rec.images[size_t(i)]), "image"));
      return reg_features[size_t(i)];
    };
    if (opt.shared_target_encoder) rec.flops_saved += double(to_register) * fl.target_encoder;
    for (size_t d = 1; d < rec.tree.levels.size(); ++d) {
      const auto& level = rec.tree.levels[d];
      for (int v : level) ++children_left[rec.tree.parent[size_t(v)]];
      for (size_t start = 0; start < level.size(); start += size_t(batch)) {
        const size_t end = std::min(level.size(), start + size_t(batch));
        // The reference sides of this batch's new parents, in one batch of their own.
        std::vector<int> new_parents;
        for (size_t k = start; k < end; ++k) {
          const int p = rec.tree.parent[size_t(level[k])];
          if (sides.count(p) || std::find(new_parents.begin(), new_parents.end(), p) != new_parents.end())
            rec.flops_saved += fl.reference_encoder + fl.reference_decoder;  // the official code re-encodes it
          else
            new_parents.push_back(p);
        }
        if (!new_parents.empty()) {
          auto side = net.reference_side(images_tensor(rec.images, new_parents), stacked(rec.pts3d, new_parents, {H, W, 3}),
                                         stacked(conf_in, new_parents, {H, W}));
          for (size_t k = 0; k < new_parents.size(); ++k) sides.emplace(new_parents[k], side.sample(int64_t(k)));
        }
        std::vector<const ReferenceSide*> refs;
        std::vector<DeviceTensor> targets;
        for (size_t k = start; k < end; ++k) {
          const int v = level[k], p = rec.tree.parent[size_t(v)];
          refs.push_back(&sides.at(p));
          targets.push_back(target_features(v));
        }
        auto out = net.register_targets(refs, targets);
        for (size_t k = start; k < end; ++k) {
          const int v = level[k], p = rec.tree.parent[size_t(v)];
          rec.pts3d[size_t(v)] = sample_values(out.at("pts3d"), int64_t(k - start));
          rec.conf[size_t(v)] = sample_values(out.at("conf"), int64_t(k - start));
          conf_in[size_t(v)] = opt.conf_feedback == ConfFeedback::Aware ? confidence_feedback(rec.conf[size_t(v)])
                                                                         : std::vector<float>(size_t(H * W), 1.0f);
          if (--children_left[p] == 0) sides.erase(p);  // no child of p left: release its side
          reg_features[size_t(v)] = DeviceTensor();
        }
        progress.advance(end - start);
      }
    }
    progress.end();
  } else {
    // DUSt3R-dagger baseline (infer-then-align): DUSt3R on (parent, child), then the
    // weighted similarity mapping the parent's DUSt3R pointmap onto its world
    // pointmap (weights: the parent's DUSt3R confidence) applied to the child.
    // The official infer_then_align applies R transposed and does not correct the
    // scale on a reflection; this is the correct s R x + t (similarity_alignment.h).
    // The pairs of a level in batches: the encoded features (kept on the host
    // for the affinity) gathered into one [B*N, C] tensor per view.
    progress.begin("DUSt3R-align", to_register);
    auto gather = [&](const std::vector<int>& ids) {
      std::vector<float> v;
      v.reserve(ids.size() * size_t(N * Ce));
      for (int i : ids) v.insert(v.end(), host_features[size_t(i)].begin(), host_features[size_t(i)].end());
      return DeviceTensor::from_floats(dust3r.context(), {int64_t(ids.size()) * N, Ce}, v, "encoder features");
    };
    for (size_t d = 1; d < rec.tree.levels.size(); ++d) {
      const auto& level = rec.tree.levels[d];
      for (size_t start = 0; start < level.size(); start += size_t(batch)) {
        const size_t end = std::min(level.size(), start + size_t(batch));
        std::vector<int> parents, children(level.begin() + long(start), level.begin() + long(end));
        for (int v : children) parents.push_back(rec.tree.parent[size_t(v)]);
        const auto g = dust3r.grid(int64_t(children.size()), H, W);
        auto out = dust3r.forward_encoded(gather(parents), gather(children), g);
        for (size_t k = 0; k < children.size(); ++k) {
          const int v = children[k], p = parents[k];
          auto parent_local = sample_values(out.at("pts3d_1"), int64_t(k));
          auto weights = sample_values(out.at("conf_1"), int64_t(k));
          auto sim = umeyama_weighted(parent_local, rec.pts3d[size_t(p)], weights);
          auto child = sample_values(out.at("pts3d_2"), int64_t(k));
          apply_similarity(sim, child);
          rec.pts3d[size_t(v)] = std::move(child);
          rec.conf[size_t(v)] = sample_values(out.at("conf_2"), int64_t(k));
        }
        progress.advance(children.size());
      }
    }
    progress.end();
  }

  estimate_cameras(rec, opt, progress);
  return rec;
}

}  // namespace r3
