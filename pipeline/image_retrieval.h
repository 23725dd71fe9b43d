#pragma once
// MASt3R's ASMK image retrieval end to end (mast3r.retrieval.processor
// Retriever on a list of images): every image loaded at the retrieval size
// (load_images(path, imsize) one by one: no consistent shape), encoded by the
// MASt3R encoder on the device, passed through the retrieval head on the
// host (model/retrieval/retrieval_head.h) and scored by ASMK against every
// other image (pipeline/retrieval/asmk_retrieval.h).
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "model/retrieval/mast3r_encoder.h"
#include "model/retrieval/retrieval_head.h"
#include "pipeline/progress.h"
#include "pipeline/retrieval/asmk_codebook.h"
#include "pipeline/retrieval/asmk_retrieval.h"

namespace r3 {

class Context;

// The three files of the official layout.
struct RetrievalFiles {
  std::string retrieval;  // the RetrievalModel checkpoint (.pth)
  std::string backbone;   // the MASt3R checkpoint; empty: args.pretrained (as given, or beside `retrieval`)
  std::string codebook;   // empty: codebook_path_for(retrieval)
};

struct RetrievalResult {
  Eigen::MatrixXd scores;              // [N, N]: query i against database image j
  std::vector<LocalFeatures> local;    // per image
  std::vector<std::string> names;      // per image (file name)
  double encode_seconds = 0, head_seconds = 0, asmk_seconds = 0;
};

class ImageRetrieval {
 public:
  // Loads and cross-checks the three files (the encoder width against the
  // head, the codebook against args.nclusters and the head's dimension);
  // throws r3::Error naming the file and the problem.
  ImageRetrieval(Context& ctx, const RetrievalFiles& files, WeightStorage storage = WeightStorage::F32);
  ~ImageRetrieval();

  const RetrievalHead& head() const { return head_; }
  const AsmkCodebook& codebook() const { return codebook_; }
  const std::string& backbone_path() const { return backbone_path_; }

  // Scores of the images (files, in order). Throws BadImage/Error naming a bad file.
  RetrievalResult run(const std::vector<std::string>& image_paths, Progress& progress,
                      const AsmkParams& params = {});
  // Frees the encoder's device memory (the next run uploads it again).
  void release_device_memory() { encoder_->release_device_memory(); }

 private:
  std::string backbone_path_;
  std::shared_ptr<EncoderCheckpoint> backbone_;
  std::unique_ptr<EncoderNetwork> encoder_;
  RetrievalHead head_;
  AsmkCodebook codebook_;
};

// ReconstructionOptions::affinity_source for ASMK: the official affinity
// (scores with the diagonal set to 1) of the images, the encoder's device
// memory freed afterwards for the reconstruction's networks.
std::function<Eigen::MatrixXd(const std::vector<std::string>&, Progress&)> make_asmk_affinity(
    std::shared_ptr<ImageRetrieval> retrieval);

}  // namespace r3
