#pragma once
// The binary ASMK kernel (asmk/kernel.py, ASMKKernel with binary=True):
// aggregation of an image's local features per visual word and the selective
// match kernel between two aggregated words.
//   aggregate:  for every word w the image's descriptors are assigned to
//               (with multiple assignment each descriptor counts for each of
//               its m nearest words), V(w) = sum_{x -> w} (x - c_w) in float32,
//               binarised b(w) = [V(w) > 0], packed 32 bits a word, first
//               dimension in the most significant bit, the last word
//               zero-padded.
//   similarity: s = 1 - 2 h(b_q, b_d) / (32 * words), h the Hamming distance
//               (the padding counts in the normaliser, as in asmk);
//               kept if s >= threshold, then raised to alpha.
#include <cstdint>
#include <vector>

#include "pipeline/retrieval/asmk_codebook.h"

namespace r3 {

struct AggregatedImage {
  int words32 = 0;                 // uint32 words per binary vector: ceil(D / 32)
  std::vector<int32_t> words;      // visual words, ascending, unique
  std::vector<uint32_t> bits;      // [words.size(), words32]
  const uint32_t* bits_of(size_t i) const { return bits.data() + i * size_t(words32); }
};

// x [n, D] row-major; assignment [n * m]: the m nearest words of each row.
AggregatedImage aggregate_binary(const AsmkCodebook& codebook, const float* x, int n,
                                 const std::vector<int32_t>& assignment, int m);

// The selective match kernel of two packed vectors of `words32` uint32:
// sigma_alpha(s) = s^alpha if s >= threshold, else "no match" (returns false).
bool asmk_match(const uint32_t* a, const uint32_t* b, int words32, float alpha, float threshold, float* out);

}  // namespace r3
