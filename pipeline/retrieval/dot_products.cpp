#include "pipeline/retrieval/dot_products.h"

#include <algorithm>
#include <vector>

#include <Eigen/Core>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define R3_DOT_AVX2 1
#endif

namespace r3 {
namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

void dot_products_eigen(const float* x, int n, const float* c, int m, int dim, float* out) {
  Eigen::Map<RowMatrix>(out, n, m).noalias() =
      Eigen::Map<const RowMatrix>(x, n, dim) * Eigen::Map<const RowMatrix>(c, m, dim).transpose();
}

#ifdef R3_DOT_AVX2

// A GEMM micro-kernel: R rows x 16 centroids over `depth` dimensions, 2R
// accumulators of 8 lanes; the 16 centroids are packed dimension-major
// (packed[d*16 + j]) so each step is two loads, R broadcasts and 2R FMAs.
// R <= 6 keeps it in the 16 registers. Measured on this machine's Xeon (one
// core, loaded): 33-35 GFLOP/s against Eigen's SSE2 GEMM's 17 at 300 x 4096 x 1024.
template <int R>
__attribute__((target("avx2,fma"))) inline void tile(const float* x, int dim, int depth, const float* packed,
                                                     float* out, int m, int valid, bool accumulate) {
  __m256 acc[R][2];
  for (int r = 0; r < R; ++r) acc[r][0] = acc[r][1] = _mm256_setzero_ps();
  for (int d = 0; d < depth; ++d) {
    const __m256 c0 = _mm256_loadu_ps(packed + size_t(d) * 16), c1 = _mm256_loadu_ps(packed + size_t(d) * 16 + 8);
    for (int r = 0; r < R; ++r) {
      const __m256 xb = _mm256_broadcast_ss(x + size_t(r) * size_t(dim) + size_t(d));
      acc[r][0] = _mm256_fmadd_ps(xb, c0, acc[r][0]);
      acc[r][1] = _mm256_fmadd_ps(xb, c1, acc[r][1]);
    }
  }
  for (int r = 0; r < R; ++r) {
    float* o = out + size_t(r) * size_t(m);
    if (accumulate) {  // a later block of dimensions
      alignas(32) float tmp[16];
      _mm256_store_ps(tmp, acc[r][0]);
      _mm256_store_ps(tmp + 8, acc[r][1]);
      for (int j = 0; j < valid; ++j) o[j] += tmp[j];
    } else if (valid == 16) {
      _mm256_storeu_ps(o, acc[r][0]);
      _mm256_storeu_ps(o + 8, acc[r][1]);
    } else {
      alignas(32) float tmp[16];
      _mm256_store_ps(tmp, acc[r][0]);
      _mm256_store_ps(tmp + 8, acc[r][1]);
      for (int j = 0; j < valid; ++j) o[j] = tmp[j];
    }
  }
}

__attribute__((target("avx2,fma"))) void dot_products_avx2(const float* x, int n, const float* c, int m, int dim,
                                                            float* out) {
  // Blocks of 256 dimensions keep the packed centroids (16 KiB) in L1.
  constexpr int kDepth = 256;
  std::vector<float> packed(size_t(kDepth) * 16);
  for (int j0 = 0; j0 < m; j0 += 16) {
    const int valid = std::min(16, m - j0);
    for (int d0 = 0; d0 < dim; d0 += kDepth) {
      const int depth = std::min(kDepth, dim - d0);
      for (int d = 0; d < depth; ++d)
        for (int j = 0; j < 16; ++j)
          packed[size_t(d) * 16 + size_t(j)] = j < valid ? c[size_t(j0 + j) * size_t(dim) + size_t(d0 + d)] : 0.f;
      const bool acc = d0 > 0;
      int i = 0;
      float* o = out + size_t(j0);
      for (; i + 6 <= n; i += 6)
        tile<6>(x + size_t(i) * size_t(dim) + size_t(d0), dim, depth, packed.data(), o + size_t(i) * size_t(m), m, valid, acc);
      const float* xr = x + size_t(i) * size_t(dim) + size_t(d0);
      float* orow = o + size_t(i) * size_t(m);
      switch (n - i) {
        case 5: tile<5>(xr, dim, depth, packed.data(), orow, m, valid, acc); break;
        case 4: tile<4>(xr, dim, depth, packed.data(), orow, m, valid, acc); break;
        case 3: tile<3>(xr, dim, depth, packed.data(), orow, m, valid, acc); break;
        case 2: tile<2>(xr, dim, depth, packed.data(), orow, m, valid, acc); break;
        case 1: tile<1>(xr, dim, depth, packed.data(), orow, m, valid, acc); break;
        default: break;
      }
    }
  }
}
#endif

}  // namespace

bool dot_products_vectorised() {
#ifdef R3_DOT_AVX2
  static const bool ok = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return ok;
#else
  return false;
#endif
}

void dot_products(const float* x, int n, const float* c, int m, int dim, float* out) {
#ifdef R3_DOT_AVX2
  if (dot_products_vectorised()) return dot_products_avx2(x, n, c, m, dim, out);
#endif
  dot_products_eigen(x, n, c, m, dim, out);
}

}  // namespace r3
