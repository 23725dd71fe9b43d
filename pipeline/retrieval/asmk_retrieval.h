#pragma once
// ASMK retrieval as the asmk package computes it for MASt3R's Retriever
// (asmk_method.py, inverted_file.py without IDF): the database images are
// quantised with `database_assignment` nearest words, aggregated and
// binarised into an inverted file; each query image is quantised with
// `query_assignment` words, aggregated, and scored against every database
// image j:
//   score(q, j) = sum_{w in W(q) ∩ W(j)} sigma(b_q(w), b_j(w)) / sqrt(|W(j)|)
//                 / sqrt(|W(q)|)
// (|W| the number of distinct visual words of an image). The affinity of the
// official pipeline is this matrix with its diagonal set to 1.
#include <vector>

#include <Eigen/Core>

#include "pipeline/retrieval/asmk_codebook.h"
#include "pipeline/retrieval/asmk_kernel.h"

namespace r3 {

using LocalFeatureMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct AsmkParams {
  int database_assignment = 1;  // build_ivf.quantize.multiple_assignment
  int query_assignment = 5;     // query_ivf.quantize.multiple_assignment
  float alpha = 3;              // query_ivf.similarity.alpha
  float threshold = 0;          // query_ivf.similarity.similarity_threshold
  unsigned threads = 0;         // for the quantisation; 0 = the hardware's
};

// The inverted file of the database: per visual word, its images and binary vectors.
class AsmkInvertedFile {
 public:
  explicit AsmkInvertedFile(const AsmkCodebook& codebook);
  void add(const AggregatedImage& image);       // the next image id
  int images() const { return int(norm_.size()); }
  // Scores of a query against every database image.
  Eigen::VectorXd search(const AggregatedImage& query, float alpha, float threshold) const;

 private:
  int words32_ = 0;
  std::vector<std::vector<int32_t>> image_of_;   // per word
  std::vector<std::vector<uint32_t>> bits_of_;   // per word, words32 per entry
  std::vector<double> norm_;                     // per image: |W(j)|
};

// The score matrix [queries, database] with queries = database = `images`
// (each [n_i, D]). Throws r3::Error on a dimension mismatch or non-finite features.
Eigen::MatrixXd asmk_score_matrix(const AsmkCodebook& codebook, const std::vector<LocalFeatureMatrix>& images,
                                  const AsmkParams& params = {});

// The official affinity: scores with the diagonal set to 1.
Eigen::MatrixXd asmk_affinity(const Eigen::MatrixXd& scores);

}  // namespace r3
