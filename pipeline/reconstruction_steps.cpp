#include "pipeline/reconstruction_steps.h"

#include <algorithm>
#include <cstring>
#include <map>

#include "model/architecture/pointmap_normalization.h"
#include "pipeline/geometry/affinity.h"
#include "pipeline/geometry/similarity_alignment.h"
#include "pipeline/image/image_io.h"
#include "runtime/context.h"

namespace r3 {
namespace {

// Image i of `images` as a batch of one [1, 3, H, W]; with `pixels` (the
// store its colours are a view into), their pages are handed back after.
HostTensor image_tensor(const std::vector<PreprocessedImage>& images, int i, const ImageResultStore* pixels) {
  const PreprocessedImage& im = images[size_t(i)];
  HostTensor t = HostTensor::from_floats({1, 3, im.height, im.width}, network_input(im));
  if (pixels) const_cast<ImageResultStore*>(pixels)->drop_resident(0, i);
  return t;
}

// Images `ids` (all of one size) as one batch [B, 3, H, W], as image_tensor.
HostTensor images_tensor(const std::vector<PreprocessedImage>& images, const std::vector<int>& ids,
                         const ImageResultStore* pixels) {
  const auto& first = images[size_t(ids[0])];
  std::vector<float> v;
  v.reserve(ids.size() * size_t(3 * first.width * first.height));
  for (int i : ids) {
    const std::vector<float> x = network_input(images[size_t(i)]);
    v.insert(v.end(), x.begin(), x.end());
    if (pixels) const_cast<ImageResultStore*>(pixels)->drop_resident(0, i);
  }
  return HostTensor::from_floats({int64_t(ids.size()), 3, first.height, first.width}, std::move(v));
}

// Values of `per_image` rows of the images `ids`, back to back ([B, ...]).
HostTensor stacked(const ImageRecords& per_image, const std::vector<int>& ids, std::vector<int64_t> item_shape) {
  std::vector<float> v;
  for (int i : ids) {
    const auto x = per_image[size_t(i)];
    v.insert(v.end(), x.begin(), x.end());
    per_image.drop_resident(size_t(i));
  }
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

std::vector<float> network_input(const PreprocessedImage& im) {
  return im.chw.empty() ? rgb_to_network_input(im.rgb) : im.chw;
}

void RegisteredPointmaps::set(size_t i, std::vector<float> pts3d_world, std::vector<float> raw_conf,
                              std::vector<float> feedback_conf) {
  // The pointmap last: has(i) is true only once all three are persisted.
  if (!feedback_conf.empty()) conf_in.set(i, std::move(feedback_conf));
  conf.set(i, std::move(raw_conf));
  pts3d.set(i, std::move(pts3d_world));
}

DeviceTensor EncodedImages::upload(Context& ctx, int i) const {
  const auto v = features[size_t(i)];
  if (v.empty()) throw Error("the encoder features of image " + std::to_string(i) + " are not available");
  DeviceTensor t = DeviceTensor::from_floats(ctx, {grid.tokens(), channels}, std::vector<float>(v.begin(), v.end()),
                                             "encoder features");
  features.drop_resident(size_t(i));
  return t;
}

std::vector<PreprocessedImage> load_reconstruction_images(const std::vector<std::string>& image_paths,
                                                          const ReconstructionOptions& opt, Progress& progress,
                                                          std::vector<SkippedImage>* skipped,
                                                          const std::string& pixel_store,
                                                          std::shared_ptr<ImageResultStore>* opened_store) {
  progress.begin("load", image_paths.size());
  LoadImagesOptions lo;
  lo.size = opt.size;
  lo.consistent_shape = opt.consistent_shape;
  // Every file is tried, so that one error lists all the bad ones.
  lo.skip_bad_images = true;
  lo.on_image = [&] { progress.advance(); };
  std::shared_ptr<ImageResultStore> store;
  int64_t stored = 0;
  if (!pixel_store.empty()) {
    // Made when the first image gives the size; indexed by loaded image (at
    // most one per input). Rewritten by every run, so it need not be durable.
    lo.keep_pixels = [&](PreprocessedImage& im) {
      const int64_t bytes = int64_t(im.width) * im.height * 3;
      if (!store) {
        store = std::make_shared<ImageResultStore>(
            ImageResultStore::create(pixel_store, int64_t(image_paths.size()), {{"rgb", bytes, 1}}));
        store->set_durable(false);
      }
      if (store->fields()[0].values_per_image != bytes)
        throw InvalidSetting("consistent_shape", "image " + im.name + " is " + std::to_string(im.width) + "x" +
                                                     std::to_string(im.height) +
                                                     " after preprocessing, unlike the first; use the consistent "
                                                     "shape (the default)");
      if (im.rgb.type() != CV_8UC3 || !im.rgb.isContinuous())
        throw Error("image " + im.name + ": the processed colours are not a packed RGB image");
      std::span<uint8_t> out = store->writable_bytes(0, stored);
      std::memcpy(out.data(), im.rgb.data, out.size());
      store->mark_complete(0, stored);
      im.rgb = cv::Mat(im.height, im.width, CV_8UC3, out.data());  // a view into the store
      std::vector<float>().swap(im.chw);                            // made again from rgb where needed
      store->drop_resident(0, stored);
      ++stored;
    };
  }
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
  if (opened_store) *opened_store = store;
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
                            Progress& progress, ImageRecords features,
                            std::shared_ptr<ImageResultStore> pixel_store) {
  const int n = int(images.size());
  const int64_t Ce = dust3r.config().enc_embed_dim;
  EncodedImages enc;
  enc.width = images[0].width;
  enc.height = images[0].height;
  enc.grid = dust3r.grid(1, enc.height, enc.width);
  enc.channels = Ce;
  enc.features = features.size() == 0 ? ImageRecords(size_t(n)) : std::move(features);
  enc.pixel_store = std::move(pixel_store);
  const int64_t N = enc.grid.tokens();
  // The images still to encode (a resumed run's are encoded, or registered and
  // their features released), `batch` at a time.
  std::vector<int> todo;
  for (int i = 0; i < n; ++i)
    if (!enc.features.has(size_t(i)) && !enc.features.was_released(size_t(i))) todo.push_back(i);
  progress.begin("encode", size_t(n));
  progress.advance(size_t(n) - todo.size());
  for (size_t start = 0; start < todo.size(); start += size_t(batch)) {
    const std::vector<int> ids(todo.begin() + long(start), todo.begin() + long(std::min(todo.size(), start + size_t(batch))));
    auto out = dust3r.encode(dust3r.upload_image(images_tensor(images, ids, enc.pixel_store.get()), "images"));
    for (size_t k = 0; k < ids.size(); ++k)
      enc.features.set(size_t(ids[k]), out.view(int64_t(k) * N * Ce, {N, Ce}).download());
    progress.advance(ids.size());
  }
  progress.end();
  return enc;
}

Eigen::MatrixXd image_affinity(const EncodedImages& encoded, int enc_dim, Progress& progress) {
  progress.begin("affinity");
  Eigen::MatrixXd a = normdist_affinity(
      encoded.features.size(),
      [&](size_t i) {
        const auto v = encoded.features[i];
        Eigen::VectorXd d = normdist_descriptor_checked(v, int(encoded.grid.h), int(encoded.grid.w), enc_dim, i);
        encoded.features.drop_resident(i);
        return d;
      });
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
  if (maps.has(size_t(root))) {  // a resumed run's
    progress.advance();
    progress.end();
    return;
  }
  Context& ctx = dust3r.context();
  auto out = dust3r.forward_encoded(encoded.upload(ctx, root), encoded.upload(ctx, partner), encoded.grid);
  maps.set(size_t(root), out.at("pts3d_1").to_float(), out.at("conf_1").to_float(),
           std::vector<float>(size_t(encoded.height) * size_t(encoded.width), 1.0f));  // all ones for the root
  progress.advance();
  progress.end();
}

int register_with_regist3r(Regist3RNetwork& net, const std::vector<PreprocessedImage>& images,
                            EncodedImages& encoded, const RegistrationForest& forest,
                            const ReconstructionOptions& opt, int batch, const StageFlops& flops,
                            RegisteredPointmaps& maps, double& flops_saved, Progress& progress) {
  progress.begin("Regist3R", size_t(forest.num_nodes()) - forest.roots.size());
  const int encodings = register_levels(net, images, encoded, forest.parent,
                                        forest.levels, opt, batch, flops, maps, flops_saved, progress);
  progress.end();
  return encodings;
}

size_t registrations_in(const std::vector<std::vector<int>>& levels) {
  size_t n = 0;
  for (size_t d = 1; d < levels.size(); ++d) n += levels[d].size();
  return n;
}

int register_levels(Regist3RNetwork& net, const std::vector<PreprocessedImage>& images, EncodedImages& encoded,
                    const std::vector<int>& parent,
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
    if (opt.shared_target_encoder) {
      // The DUSt3R features, uploaded to this device.
      if (!reg_features[size_t(i)].valid()) reg_features[size_t(i)] = encoded.upload(net.context(), i);
      return reg_features[size_t(i)];
    }
    if (!reg_features[size_t(i)].valid()) {
      reg_features[size_t(i)] =
          net.encode(net.upload_image(image_tensor(images, i, encoded.pixel_store.get()), "image"));
      ++target_encodings;
    }
    return reg_features[size_t(i)];
  };
  if (opt.shared_target_encoder) flops_saved += double(to_register) * flops.target_encoder;
  for (size_t d = 1; d < levels.size(); ++d) {
    // A resumed run's registered nodes are left out (each image's result does
    // not depend on what else is in its batch).
    std::vector<int> level;
    for (int v : levels[d]) {
      if (maps.has(size_t(v))) {
        progress.advance();
        // Regist3R's own target encoder encoded it then (the count is the whole run's).
        if (!opt.shared_target_encoder) ++target_encodings;
        continue;
      }
      level.push_back(v);
    }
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
        auto side = net.reference_side(images_tensor(images, new_parents, encoded.pixel_store.get()), stacked(maps.pts3d, new_parents, {H, W, 3}),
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
        std::vector<float> conf = sample_values(out.at("conf"), int64_t(k - start));
        std::vector<float> conf_in = opt.conf_feedback == ConfFeedback::Aware ? confidence_feedback(conf)
                                                                               : std::vector<float>(size_t(H * W), 1.0f);
        maps.set(size_t(v), sample_values(out.at("pts3d"), int64_t(k - start)), std::move(conf), std::move(conf_in));
        if (--children_left[p] == 0) sides.erase(p);  // no child of p left: release its side
        reg_features[size_t(v)] = DeviceTensor();
        if (encoded.release_registered) encoded.features.release(size_t(v));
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
    for (int i : ids) {
      const auto x = encoded.features[size_t(i)];
      v.insert(v.end(), x.begin(), x.end());
      encoded.features.drop_resident(size_t(i));
    }
    return DeviceTensor::from_floats(dust3r.context(), {int64_t(ids.size()) * N, Ce}, v, "encoder features");
  };
  for (size_t d = 1; d < forest.levels.size(); ++d) {
    const auto& level = forest.levels[d];
    for (size_t start = 0; start < level.size(); start += size_t(batch)) {
      const size_t end = std::min(level.size(), start + size_t(batch));
      std::vector<int> parents, children;
      for (size_t k = start; k < end; ++k)
        if (!maps.has(size_t(level[k]))) children.push_back(level[k]);  // a resumed run's are done
      progress.advance(end - start - children.size());
      if (children.empty()) continue;
      for (int v : children) parents.push_back(forest.parent[size_t(v)]);
      const auto g = dust3r.grid(int64_t(children.size()), encoded.height, encoded.width);
      auto out = dust3r.forward_encoded(gather(parents), gather(children), g);
      for (size_t k = 0; k < children.size(); ++k) {
        const int v = children[k], p = parents[k];
        auto child = sample_values(out.at("pts3d_2"), int64_t(k));
        align_pair_to_world(sample_values(out.at("pts3d_1"), int64_t(k)), sample_values(out.at("conf_1"), int64_t(k)),
                            maps.pts3d[size_t(p)], child);
        maps.pts3d.drop_resident(size_t(p));
        maps.set(size_t(v), std::move(child), sample_values(out.at("conf_2"), int64_t(k)), {});
      }
      progress.advance(children.size());
    }
  }
  progress.end();
}

}  // namespace r3
