#include "pipeline/retrieval/nearest_centroids.h"

#include <algorithm>
#include <atomic>
#include <mutex>
#include <thread>
#include <utility>

#include <Eigen/Core>

#include "core/error.h"
#include "core/parallel.h"
#include "pipeline/retrieval/dot_products.h"

namespace r3 {
namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Candidate = std::pair<float, int32_t>;  // (distance, centroid), ordered lexicographically

// The k best of one row so far, sorted ascending.
struct TopK {
  std::vector<Candidate> best;
  int k = 0;
  void offer(float d, int32_t c) {
    if (int(best.size()) == k && !(Candidate{d, c} < best.back())) return;
    auto at = std::upper_bound(best.begin(), best.end(), Candidate{d, c});
    best.insert(at, {d, c});
    if (int(best.size()) > k) best.pop_back();
  }
};

constexpr int kBlock = 1024;  // centroids per GEMM

}  // namespace

std::vector<int32_t> nearest_centroids(const AsmkCodebook& cb, const float* x, int n, int k, unsigned threads) {
  if (k <= 0 || k > cb.size)
    throw Error("nearest_centroids: " + std::to_string(k) + " neighbours requested from " + std::to_string(cb.size) +
                " centroids");
  if (n <= 0) return {};
  const Eigen::Map<const RowMatrix> X(x, n, cb.dim);
  const Eigen::VectorXf xnorm = X.rowwise().squaredNorm();
  const int blocks = (cb.size + kBlock - 1) / kBlock;
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  threads = std::min<unsigned>(threads, unsigned(blocks));

  std::vector<TopK> merged(static_cast<size_t>(n));
  for (auto& t : merged) t.k = k;
  std::atomic<int> next{0};
  std::mutex merge_mutex;
  auto work = [&] {
    std::vector<TopK> local(static_cast<size_t>(n));
    for (auto& t : local) t.k = k;
    std::vector<float> dots(size_t(n) * kBlock);  // [n, block] row-major
    for (int b; (b = next.fetch_add(1)) < blocks;) {
      const int c0 = b * kBlock, nc = std::min(kBlock, cb.size - c0);
      dot_products(x, n, cb.centroid(c0), nc, cb.dim, dots.data());
      for (int i = 0; i < n; ++i) {
        TopK& best = local[size_t(i)];
        const float* row = dots.data() + size_t(i) * size_t(nc);
        for (int j = 0; j < nc; ++j) best.offer(xnorm[i] + cb.sq_norms[size_t(c0 + j)] - 2 * row[j], c0 + j);
      }
    }
    std::lock_guard<std::mutex> lock(merge_mutex);
    for (int i = 0; i < n; ++i)
      for (auto& [d, c] : local[size_t(i)].best) merged[size_t(i)].offer(d, c);
  };
  run_on_threads(threads, work);

  std::vector<int32_t> ids(size_t(n) * size_t(k));
  for (int i = 0; i < n; ++i)
    for (int r = 0; r < k; ++r) ids[size_t(i) * size_t(k) + size_t(r)] = merged[size_t(i)].best[size_t(r)].second;
  return ids;
}

}  // namespace r3
