#pragma once
// Exact k nearest centroids in squared L2 distance, as faiss's IndexFlatL2
// returns them (the quantisation step of ASMK): a blocked brute force,
// d(x, c) = ||x||^2 + ||c||^2 - 2 <x, c> with the dot products in float32
// (pipeline/retrieval/dot_products.h) over blocks of 1024 centroids, the
// blocks split over threads, a running top-k per row. At 65,536 x 1024 a
// k-d tree prunes nothing (the dimension is far above log2 K), so the brute
// force is both exact and the fastest.
#include <cstdint>
#include <vector>

#include "pipeline/retrieval/asmk_codebook.h"

namespace r3 {

// ids[i*k + r]: the r-th nearest centroid of row i of x [n, dim] (row-major),
// nearest first; equal distances keep the lower centroid index first.
// k <= codebook.size. `threads` 0 = the hardware's.
std::vector<int32_t> nearest_centroids(const AsmkCodebook& codebook, const float* x, int n, int k,
                                       unsigned threads = 0);

}  // namespace r3
