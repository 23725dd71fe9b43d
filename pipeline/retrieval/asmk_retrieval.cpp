#include "pipeline/retrieval/asmk_retrieval.h"

#include <cmath>

#include "core/error.h"
#include "pipeline/retrieval/nearest_centroids.h"

namespace r3 {

AsmkInvertedFile::AsmkInvertedFile(const AsmkCodebook& cb)
    : words32_((cb.dim + 31) / 32), image_of_(size_t(cb.size)), bits_of_(size_t(cb.size)) {}

void AsmkInvertedFile::add(const AggregatedImage& im) {
  if (im.words32 != words32_) throw Error("AsmkInvertedFile: binary vectors of another width");
  const int32_t id = int32_t(norm_.size());
  for (size_t i = 0; i < im.words.size(); ++i) {
    image_of_[size_t(im.words[i])].push_back(id);
    bits_of_[size_t(im.words[i])].insert(bits_of_[size_t(im.words[i])].end(), im.bits_of(i), im.bits_of(i) + words32_);
  }
  norm_.push_back(double(im.words.size()));
}

Eigen::VectorXd AsmkInvertedFile::search(const AggregatedImage& q, float alpha, float threshold) const {
  Eigen::VectorXd scores = Eigen::VectorXd::Zero(images());
  for (size_t i = 0; i < q.words.size(); ++i) {
    const auto& ids = image_of_[size_t(q.words[i])];
    const auto& bits = bits_of_[size_t(q.words[i])];
    for (size_t e = 0; e < ids.size(); ++e) {
      float s = 0;
      if (!asmk_match(q.bits_of(i), bits.data() + e * size_t(words32_), words32_, alpha, threshold, &s)) continue;
      // float32 as in asmk (sim is a float32 array divided in place).
      scores[ids[e]] += double(float(s / std::sqrt(norm_[size_t(ids[e])])));
    }
  }
  if (!q.words.empty()) scores /= std::sqrt(double(q.words.size()));
  return scores;
}

Eigen::MatrixXd asmk_score_matrix(const AsmkCodebook& cb, const std::vector<LocalFeatureMatrix>& images,
                                  const AsmkParams& p) {
  if (images.empty()) throw Error("ASMK: no images");
  if (p.database_assignment < 1 || p.query_assignment < 1 || p.query_assignment > cb.size ||
      p.database_assignment > cb.size)
    throw Error("ASMK: multiple assignment must be between 1 and the codebook size " + std::to_string(cb.size));
  for (size_t i = 0; i < images.size(); ++i) {
    if (images[i].rows() > 0 && images[i].cols() != cb.dim)
      throw Error("ASMK: image " + std::to_string(i) + " has features of dimension " + std::to_string(images[i].cols()) +
                  " but the codebook's centroids have " + std::to_string(cb.dim));
    if (!images[i].allFinite()) throw Error("ASMK: image " + std::to_string(i) + " has non-finite local features");
  }
  // Quantise each image once with the larger assignment: the m nearest words
  // for m <= that are its prefix.
  const int m_max = std::max(p.database_assignment, p.query_assignment);
  std::vector<AggregatedImage> db(images.size()), queries(images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    const int n = int(images[i].rows());
    const auto ids = nearest_centroids(cb, images[i].data(), n, m_max, p.threads);
    auto prefix = [&](int m) {
      std::vector<int32_t> out(size_t(n) * size_t(m));
      for (int r = 0; r < n; ++r)
        for (int j = 0; j < m; ++j) out[size_t(r) * size_t(m) + size_t(j)] = ids[size_t(r) * size_t(m_max) + size_t(j)];
      return out;
    };
    db[i] = aggregate_binary(cb, images[i].data(), n, prefix(p.database_assignment), p.database_assignment);
    queries[i] = aggregate_binary(cb, images[i].data(), n, prefix(p.query_assignment), p.query_assignment);
  }
  AsmkInvertedFile ivf(cb);
  for (auto& im : db) ivf.add(im);
  Eigen::MatrixXd scores(Eigen::Index(images.size()), Eigen::Index(images.size()));
  for (size_t q = 0; q < queries.size(); ++q) scores.row(Eigen::Index(q)) = ivf.search(queries[q], p.alpha, p.threshold).transpose();
  return scores;
}

Eigen::MatrixXd asmk_affinity(const Eigen::MatrixXd& scores) {
  Eigen::MatrixXd a = scores;
  a.diagonal().setOnes();
  return a;
}

}  // namespace r3
