#include "pipeline/reconstruction_steps.h"

#include <algorithm>
#include <map>

#include "model/architecture/pointmap_normalization.h"
#include "pipeline/geometry/affinity.h"
#include "pipeline/geometry/similarity_alignment.h"
#include "pipeline/image/image_io.h"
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

// Sample `b` of a batched network output [B, ...]; only that sample is read
// (the outputs are float32, so no conversion of the whole batch per sample).
std::vector<float> sample_values(const HostTensor& t, int64_t b) {
  const int64_t per = t.numel() / t.shape[0];
  if (t.dtype == DType::F32) {
    const auto v = t.view<float>().subspan(size_t(b * per), size_t(per));
    return std::vector<float>(v.begin(), v.end());
  }
  auto v = t.to_float();
  return std::vector<float>(v.begin() + b * per, v.begin() + (b + 1) * per);
}

}  // namespace

std::vector<PreprocessedImage> load_reconstruction_images(const std::vector<std::string>& image_paths,
                                                          const ReconstructionOptions& opt, Progress& progress,
                                                          std::vector<SkippedImage>* skipped) {
  progress.begin("load", image_paths.size());
  LoadImagesOptions lo;
  lo.size = opt.size;
  lo.consistent_shape = opt.consistent_shape;
  // Every file is tried, so that one error lists all the bad ones.
  lo.skip_bad_images = true;
  lo.on_image = [&] { progress.advance(); };
  LoadedImages loaded;
  try {
    loaded = load_images(image_paths, lo);
  } catch (...) {
    progress.end();
    throw;
  }
  progress.end();
  for (auto& w : loaded.warnings) progress.note(w);
  if (!loaded.skipped.empty()) {
    const std::string count =
        std::to_string(loaded.skipped.size()) + " of " + std::to_string(image_paths.size()) + " images";
    const std::string list = skipped_images_text(loaded.skipped);
    if (!opt.skip_bad_images) throw InvalidSetting("skip_bad_images", count + " cannot be used: " + list);
    progress.note("left out " + count + " that cannot be used (listed as skipped_images in the scene metadata): " + list);
  }
  if (skipped) *skipped = loaded.skipped;
  auto& images = loaded.images;
  if (images.empty()) throw Error("no images");
  const int H = images[0].height, W = images[0].width;
  for (auto& im : images)
    if (im.height != H || im.width != W)
      throw InvalidSetting("consistent_shape", "image " + im.name + " is " + std::to_string(im.width) + "x" +
                                                   std::to_string(im.height) + " after preprocessing, the first is " +
                                                   std::to_string(W) + "x" + std::to_string(H) +
                                                   "; use the consistent shape (the default)");
  return images;
}

int choose_batch(const ReconstructionOptions& opt, Context& ctx, int width, int height) {
  if (opt.batch) return *opt.batch;
  const TunedEntry* e = ctx.tuning().find(batch_shape_class(width, height));
  return e ? std::max(1, e->config.get("batch", 8)) : 8;
}

EncodedImages encode_images(Dust3rNetwork& dust3r, const std::vector<PreprocessedImage>& images, int batch,
                            Progress& progress) {
  const int n = int(images.size());
  const int64_t Ce = dust3r.config().enc_embed_dim;
  EncodedImages enc;
  enc.width = images[0].width;
  enc.height = images[0].height;
  enc.grid = dust3r.grid(1, enc.height, enc.width);
  enc.features.resize(size_t(n));
  enc.host.resize(size_t(n));
  const int64_t N = enc.grid.tokens();
  progress.begin("encode", size_t(n));
  for (int start = 0; start < n; start += batch) {
    const int count = std::min(batch, n - start);
    std::vector<int> ids(static_cast<size_t>(count));
    for (int k = 0; k < count; ++k) ids[size_t(k)] = start + k;
    auto out = dust3r.encode(dust3r.upload_image(images_tensor(images, ids), "images"));
    for (int k = 0; k < count; ++k) {
      enc.features[size_t(start + k)] = out.view(k * N * Ce, {N, Ce});
      enc.host[size_t(start + k)] = enc.features[size_t(start + k)].download();
    }
    progress.advance(size_t(count));
  }
  progress.end();
  return enc;
}

Eigen::MatrixXd image_affinity(const EncodedImages& encoded, int enc_dim, Progress& progress) {
  progress.begin("affinity");
  Eigen::MatrixXd a = normdist_affinity(encoded.host, int(encoded.grid.h), int(encoded.grid.w), enc_dim);
  progress.end();
  return a;
}

DistancePrecision distance_precision(const ReconstructionOptions& opt) {
  // ASMK scores (an affinity source) are float64 in the official code, normdist float32.
  return opt.affinity_source ? DistancePrecision::Float64 : DistancePrecision::Float32;
}

RegistrationTree choose_tree(const Eigen::MatrixXd& affinity, const ReconstructionOptions& opt, Progress& progress) {
  const int n = int(affinity.rows());
  progress.begin("tree");
  if (opt.root >= n)
    throw InvalidSetting("root", "root image " + std::to_string(opt.root) + " out of range: " + std::to_string(n) +
                                     " images");
  RegistrationTree tree = build_registration_tree(affinity, opt.tree, opt.compress, opt.root, distance_precision(opt));
  progress.end();
  return tree;
}

int bootstrap_partner(const RegistrationForest& forest, int root) {
  const auto& children = forest.children[size_t(root)];
  return children.empty() ? root : children[0];
}

void bootstrap_root(Dust3rNetwork& dust3r, const EncodedImages& encoded, int root, int partner,
                    const StageFlops& flops, RegisteredPointmaps& maps, double& flops_saved, Progress& progress) {
  progress.begin("DUSt3R", 1, "pair");
  flops_saved += 2 * flops.target_encoder;  // the official bootstrap re-encodes both images
  auto out = dust3r.forward_encoded(encoded.features[size_t(root)], encoded.features[size_t(partner)], encoded.grid);
  maps.pts3d[size_t(root)] = out.at("pts3d_1").to_float();
  maps.conf[size_t(root)] = out.at("conf_1").to_float();
  maps.conf_in[size_t(root)].assign(size_t(encoded.height) * size_t(encoded.width), 1.0f);  // all ones for the root
  progress.advance();
  progress.end();
}

int register_with_regist3r(Regist3RNetwork& net, const std::vector<PreprocessedImage>& images,
                            const EncodedImages& encoded, const RegistrationForest& forest,
                            const ReconstructionOptions& opt, int batch, const StageFlops& flops,
                            RegisteredPointmaps& maps, double& flops_saved, Progress& progress) {
  progress.begin("Regist3R", size_t(forest.num_nodes()) - forest.roots.size());
  const int encodings = register_levels(net, images, encoded, /*features_on_this_device=*/true, forest.parent,
                                        forest.levels, opt, batch, flops, maps, flops_saved, progress);
  progress.end();
  return encodings;
}

size_t registrations_in(const std::vector<std::vector<int>>& levels) {
  size_t n = 0;
  for (size_t d = 1; d < levels.size(); ++d) n += levels[d].size();
  return n;
}

int register_levels(Regist3RNetwork& net, const std::vector<PreprocessedImage>& images, const EncodedImages& encoded,
                    bool features_on_this_device, const std::vector<int>& parent,
                    const std::vector<std::vector<int>>& levels, const ReconstructionOptions& opt, int batch,
                    const StageFlops& flops, RegisteredPointmaps& maps, double& flops_saved, Progress& progress) {
  const int n = int(images.size());
  const int H = images[0].height, W = images[0].width;
  const size_t to_register = registrations_in(levels);
  std::map<int, ReferenceSide> sides;      // parent -> its reference side
  std::map<int, int> children_left;        // parent -> children not yet registered
  std::vector<DeviceTensor> reg_features(static_cast<size_t>(n));
  int target_encodings = 0;
  auto target_features = [&](int i) -> const DeviceTensor& {
    if (opt.shared_target_encoder && features_on_this_device) return encoded.features[size_t(i)];
    if (opt.shared_target_encoder) {
      // The DUSt3R features of another device (or rank), uploaded to this one.
      if (!reg_features[size_t(i)].valid())
        reg_features[size_t(i)] =
            DeviceTensor::from_floats(net.context(), {encoded.grid.tokens(), int64_t(encoded.host[size_t(i)].size()) /
                                                                                   encoded.grid.tokens()},
                                      encoded.host[size_t(i)], "shared target features");
      return reg_features[size_t(i)];
    }
    if (!reg_features[size_t(i)].valid()) {
      reg_features[size_t(i)] = net.encode(net.upload_image(image_tensor(images[size_t(i)]), "image"));
      ++target_encodings;
    }
    return reg_features[size_t(i)];
  };
  if (opt.shared_target_encoder) flops_saved += double(to_register) * flops.target_encoder;
  for (size_t d = 1; d < levels.size(); ++d) {
    const auto& level = levels[d];
    for (int v : level) ++children_left[parent[size_t(v)]];
    for (size_t start = 0; start < level.size(); start += size_t(batch)) {
      const size_t end = std::min(level.size(), start + size_t(batch));
      // The reference sides of this batch's new parents, in one batch of their own.
      std::vector<int> new_parents;
      for (size_t k = start; k < end; ++k) {
        const int p = parent[size_t(level[k])];
        if (sides.count(p) || std::find(new_parents.begin(), new_parents.end(), p) != new_parents.end())
          flops_saved += flops.reference_encoder + flops.reference_decoder;  // the official code re-encodes it
        else
          new_parents.push_back(p);
      }
      if (!new_parents.empty()) {
        auto side = net.reference_side(images_tensor(images, new_parents), stacked(maps.pts3d, new_parents, {H, W, 3}),
                                       stacked(maps.conf_in, new_parents, {H, W}));
        for (size_t k = 0; k < new_parents.size(); ++k) sides.emplace(new_parents[k], side.sample(int64_t(k)));
      }
      std::vector<const ReferenceSide*> refs;
      std::vector<DeviceTensor> targets;
      for (size_t k = start; k < end; ++k) {
        const int v = level[k], p = parent[size_t(v)];
        refs.push_back(&sides.at(p));
        targets.push_back(target_features(v));
      }
      auto out = net.register_targets(refs, targets);
      for (size_t k = start; k < end; ++k) {
        const int v = level[k], p = parent[size_t(v)];
        maps.pts3d[size_t(v)] = sample_values(out.at("pts3d"), int64_t(k - start));
        maps.conf[size_t(v)] = sample_values(out.at("conf"), int64_t(k - start));
        maps.conf_in[size_t(v)] = opt.conf_feedback == ConfFeedback::Aware ? confidence_feedback(maps.conf[size_t(v)])
                                                                            : std::vector<float>(size_t(H * W), 1.0f);
        if (--children_left[p] == 0) sides.erase(p);  // no child of p left: release its side
        reg_features[size_t(v)] = DeviceTensor();
      }
      progress.advance(end - start);
    }
  }
  return target_encodings;
}

void register_with_dust3r_dagger(Dust3rNetwork& dust3r, const EncodedImages& encoded, const RegistrationForest& forest,
                                 int batch, RegisteredPointmaps& maps, Progress& progress) {
  // The official infer_then_align applies R transposed and does not correct the
  // scale on a reflection; this is the correct s R x + t (similarity_alignment.h).
  // The encoded features (kept on the host for the affinity) are gathered into
  // one [B*N, C] tensor per view.
  const int64_t N = encoded.grid.tokens(), Ce = dust3r.config().enc_embed_dim;
  const size_t to_register = size_t(forest.num_nodes()) - forest.roots.size();
  progress.begin("DUSt3R-align", to_register);
  auto gather = [&](const std::vector<int>& ids) {
    std::vector<float> v;
    v.reserve(ids.size() * size_t(N * Ce));
    for (int i : ids) v.insert(v.end(), encoded.host[size_t(i)].begin(), encoded.host[size_t(i)].end());
    return DeviceTensor::from_floats(dust3r.context(), {int64_t(ids.size()) * N, Ce}, v, "encoder features");
  };
  for (size_t d = 1; d < forest.levels.size(); ++d) {
    const auto& level = forest.levels[d];
    for (size_t start = 0; start < level.size(); start += size_t(batch)) {
      const size_t end = std::min(level.size(), start + size_t(batch));
      std::vector<int> parents, children(level.begin() + long(start), level.begin() + long(end));
      for (int v : children) parents.push_back(forest.parent[size_t(v)]);
      const auto g = dust3r.grid(int64_t(children.size()), encoded.height, encoded.width);
      auto out = dust3r.forward_encoded(gather(parents), gather(children), g);
      for (size_t k = 0; k < children.size(); ++k) {
        const int v = children[k], p = parents[k];
        auto child = sample_values(out.at("pts3d_2"), int64_t(k));
        align_pair_to_world(sample_values(out.at("pts3d_1"), int64_t(k)), sample_values(out.at("conf_1"), int64_t(k)),
                            maps.pts3d[size_t(p)], child);
        maps.pts3d[size_t(v)] = std::move(child);
        maps.conf[size_t(v)] = sample_values(out.at("conf_2"), int64_t(k));
      }
      progress.advance(children.size());
    }
  }
  progress.end();
}

}  // namespace r3
