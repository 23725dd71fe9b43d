#pragma once
// The ASMK codebook of MASt3R retrieval: asmk's Codebook.state_dict() pickled
// by the asmk package, {'type': 'Codebook', 'params': {'size': K},
// 'state': {'centroids': float32 ndarray [K, D]}}, read through the restricted
// unpickler (numpy vocabulary: nothing is imported or run).
#include <string>
#include <vector>

namespace r3 {

struct AsmkCodebook {
  std::string source_path;
  int size = 0;                  // K
  int dim = 0;                   // D
  std::vector<float> centroids;  // [K, D] row-major
  std::vector<float> sq_norms;   // [K] ||c_k||^2 (float32, as faiss keeps them)
  const float* centroid(int k) const { return centroids.data() + size_t(k) * size_t(dim); }
};

// Where the official Retriever looks for the codebook of a retrieval checkpoint:
// beside it, its file name up to the last '_' plus "_codebook.pkl"
// (".../X_trainingfree.pth" -> ".../X_codebook.pkl").
std::string codebook_path_for(const std::string& retrieval_checkpoint);

// Loads and checks a codebook. `expected_size` (args.nclusters) and
// `expected_dim` (the retrieval head's feature width) are checked when > 0.
// Throws r3::Error naming the file and the problem.
AsmkCodebook load_asmk_codebook(const std::string& path, int expected_size = 0, int expected_dim = 0);

// A codebook from given centroids (tests, benchmarks).
AsmkCodebook make_asmk_codebook(std::vector<float> centroids, int size, int dim);

}  // namespace r3
