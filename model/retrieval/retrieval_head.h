#pragma once
// The retrieval head of MASt3R's RetrievalModel (mast3r/retrieval/model.py),
// applied on the host to the encoder tokens of one image:
//   x = prewhiten(tokens)                     (x - m) P in float64, cast to float32
//   y = projector(x) [+ x if residual]        Linear (-> LayerNorm -> GELU -> Linear)*
//   attention a = ||y||_2                      per token (featweights 'l2norm')
//   z = postwhiten(y)                          (y - m) P in float64, cast to float32
//   the nfeat tokens of largest a (descending): local features z, attention a, indices.
// The retrieval checkpoint (`{'model': state, 'args': Namespace}`) is read
// through the restricted unpickler; nothing of it is executed.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace r3 {

// A PCA whitener: out = (x - m) P, kept in float64 as the checkpoint stores it.
struct Whitener {
  Eigen::RowVectorXd m;   // [1, dim]
  Eigen::MatrixXd p;      // [dim, dim]
};

struct ProjectorLayer {
  Eigen::MatrixXd weight;      // Linear [out, in]
  Eigen::VectorXd bias;        // [out]
  bool norm_gelu = false;      // followed by LayerNorm(out) and GELU (every layer but the last)
  Eigen::VectorXd ln_weight, ln_bias;
};

struct RetrievalHead {
  std::string source_path;
  int backbone_dim = 0;              // encoder width the head reads
  int dim = 0;                       // local feature width (hdims[-1], or backbone_dim)
  std::optional<Whitener> prewhiten, postwhiten;
  std::vector<ProjectorLayer> projector;  // empty: identity
  bool residual = false;
  double nfeat = 300;                // > 0: count; in [-1, 0): fraction of the tokens
  int nclusters = 0;                 // codebook size the head was trained with (args.nclusters)
  int imsize = 512;                  // args.imsize: the load_images size
  std::vector<int> hdims;

  std::string pretrained;            // args.pretrained: the MASt3R checkpoint it was trained on ("" if absent)

  int features_for(int tokens) const;  // min(nfeat, tokens) as how_select_local computes it
};

// Loads a RetrievalModel checkpoint. Throws r3::Error naming the file and the
// key or argument: a missing or misshapen tensor, an unexpected one (the
// official loader asserts there are none), featweights other than 'l2norm',
// bad hdims. `backbone_dim` is the encoder width (checked against the tensors).
RetrievalHead load_retrieval_head(const std::string& path, int backbone_dim);

// args.pretrained of a retrieval checkpoint ("" when absent), read before the
// backbone is known (the official Retriever loads that backbone by default).
std::string retrieval_pretrained(const std::string& path);

struct LocalFeatures {
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> features;  // [nfeat, dim]
  std::vector<float> attention;      // [nfeat], descending
  std::vector<int32_t> token_index;  // [nfeat]
};

// The head on one image's encoder tokens [tokens, backbone_dim] (row-major).
// Ties in attention keep the lower token index first.
LocalFeatures select_local_features(const RetrievalHead& head, const float* tokens, int n_tokens);

}  // namespace r3
