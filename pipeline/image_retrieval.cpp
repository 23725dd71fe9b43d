#include "pipeline/image_retrieval.h"

#include <chrono>
#include <filesystem>

#include "core/error.h"
#include "pipeline/image/preprocess.h"
#include "runtime/context.h"

namespace r3 {
namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::string resolve_backbone(const RetrievalFiles& f) {
  if (!f.backbone.empty()) return f.backbone;
  const std::string pre = retrieval_pretrained(f.retrieval);
  if (pre.empty())
    throw Error(f.retrieval + ": args.pretrained names no MASt3R checkpoint; give the backbone (--retrieval-backbone)");
  namespace fs = std::filesystem;
  if (fs::path(pre).is_absolute() && fs::is_regular_file(pre)) return pre;
  const fs::path beside = fs::path(f.retrieval).parent_path() / fs::path(pre).filename();
  if (fs::is_regular_file(beside)) return beside.string();
  if (fs::is_regular_file(pre)) return pre;
  throw Error(f.retrieval + ": its MASt3R backbone '" + pre + "' (args.pretrained) is neither a file nor beside it; "
              "give it (--retrieval-backbone)");
}

}  // namespace

ImageRetrieval::ImageRetrieval(Context& ctx, const RetrievalFiles& files, WeightStorage storage) {
  if (files.retrieval.empty()) throw Error("ASMK retrieval needs a retrieval checkpoint (--retrieval)");
  backbone_path_ = resolve_backbone(files);
  backbone_ = load_encoder_checkpoint(backbone_path_);
  head_ = load_retrieval_head(files.retrieval, backbone_->desc.enc_embed_dim);
  const std::string cb = files.codebook.empty() ? codebook_path_for(files.retrieval) : files.codebook;
  codebook_ = load_asmk_codebook(cb, head_.nclusters, head_.dim);
  encoder_ = std::make_unique<EncoderNetwork>(ctx, backbone_, storage);
}

ImageRetrieval::~ImageRetrieval() = default;

RetrievalResult ImageRetrieval::run(const std::vector<std::string>& paths, Progress& progress, const AsmkParams& params) {
  if (paths.empty()) throw Error("retrieval: no images");
  RetrievalResult r;
  std::vector<LocalFeatureMatrix> features;
  progress.begin("retrieval features", paths.size());
  for (const std::string& path : paths) {
    // load_images(path, imsize) of one image: its own shape.
    const auto images = load_images({path}, head_.imsize, /*consistent_shape=*/false);
    const PreprocessedImage& im = images.at(0);
    auto t0 = std::chrono::steady_clock::now();
    HostTensor img = HostTensor::from_floats({1, 3, im.height, im.width}, im.chw);
    DeviceTensor tokens = encoder_->encode(encoder_->upload_image(img, "retrieval image"));
    const std::vector<float> host = tokens.download();
    r.encode_seconds += seconds_since(t0);
    t0 = std::chrono::steady_clock::now();
    const int n_tokens = int(host.size() / size_t(head_.backbone_dim));
    r.local.push_back(select_local_features(head_, host.data(), n_tokens));
    features.push_back(r.local.back().features);
    r.names.push_back(im.name);
    r.head_seconds += seconds_since(t0);
    progress.advance();
  }
  progress.end();
  progress.begin("ASMK");
  auto t0 = std::chrono::steady_clock::now();
  r.scores = asmk_score_matrix(codebook_, features, params);
  r.asmk_seconds = seconds_since(t0);
  progress.end();
  return r;
}

std::function<Eigen::MatrixXd(const std::vector<std::string>&, Progress&)> make_asmk_affinity(
    std::shared_ptr<ImageRetrieval> retrieval) {
  return [retrieval](const std::vector<std::string>& paths, Progress& progress) {
    const RetrievalResult r = retrieval->run(paths, progress);
    retrieval->release_device_memory();
    return asmk_affinity(r.scores);
  };
}

}  // namespace r3
