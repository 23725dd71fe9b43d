// `regist3r bench retrieval`: ASMK retrieval (quantisation, aggregation,
// inverted file, scores) at the scale of the official checkpoints — a codebook
// of 65,536 centroids x 1024 dims and 300 local features per image — on random
// features, for several image counts. Reports the time of each step and the
// peak host memory.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <thread>

#include "pipeline/retrieval/asmk_codebook.h"
#include "pipeline/retrieval/asmk_kernel.h"
#include "pipeline/retrieval/asmk_retrieval.h"
#include "pipeline/retrieval/nearest_centroids.h"
#include "tools/bench/bench.h"
#include "tools/flag_set.h"
#include "tools/host_memory.h"

namespace r3::bench {
namespace {

struct Settings {
  std::vector<int> images = {100, 1000};
  int centroids = 65536, dim = 1024, features = 300;
  unsigned threads = 0;
};

std::vector<float> unit_rows(size_t rows, int dim, std::mt19937& rng) {
  std::normal_distribution<float> g;
  std::vector<float> v(rows * size_t(dim));
  for (size_t r = 0; r < rows; ++r) {
    double n = 0;
    for (int d = 0; d < dim; ++d) n += double(v[r * size_t(dim) + size_t(d)] = g(rng)) * v[r * size_t(dim) + size_t(d)];
    const float inv = float(1 / std::sqrt(n));
    for (int d = 0; d < dim; ++d) v[r * size_t(dim) + size_t(d)] *= inv;
  }
  return v;
}

double since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int run_retrieval_bench(const std::vector<std::string>& argv) {
  using Flag = tools::FlagSpec<Settings>;
  const tools::FlagSet<Settings> flags(
      "bench retrieval", "", "",
      {Flag{"images", "N,N,...", "100,1000", "image counts to time",
            [](Settings& s, const std::string& v) {
              s.images.clear();
              size_t b = 0;
              while (b <= v.size()) {
                size_t e = v.find(',', b);
                if (e == std::string::npos) e = v.size();
                s.images.push_back(tools::parse_int(v.substr(b, e - b)));
                b = e + 1;
              }
            }},
       Flag{"centroids", "K", "65536", "codebook size", [](Settings& s, const std::string& v) { s.centroids = tools::parse_int(v); }},
       Flag{"dim", "D", "1024", "feature dimension", [](Settings& s, const std::string& v) { s.dim = tools::parse_int(v); }},
       Flag{"features", "F", "300", "local features per image", [](Settings& s, const std::string& v) { s.features = tools::parse_int(v); }},
       Flag{"threads", "T", "all cores", "threads of the quantisation", [](Settings& s, const std::string& v) { s.threads = unsigned(tools::parse_int(v)); }}});
  Settings s;
  if (flags.parse(argv, s).help) {
    std::printf("%s", flags.usage().c_str());
    return 0;
  }
  return flags.run([&] {
    std::mt19937 rng(1);
    auto t0 = std::chrono::steady_clock::now();
    const AsmkCodebook cb = make_asmk_codebook(unit_rows(size_t(s.centroids), s.dim, rng), s.centroids, s.dim);
    std::printf("codebook %d x %d (%.0f MiB), %d features per image, %u threads; made in %.1f s\n", s.centroids, s.dim,
                double(cb.centroids.size() * 4) / double(1 << 20), s.features,
                s.threads ? s.threads : std::thread::hardware_concurrency(), since(t0));
    std::printf("%8s %12s %12s %12s %12s %12s %14s\n", "images", "quantise s", "aggregate s", "scores s", "total s",
                "ms/image", "peak RSS MiB");
    for (int n : s.images) {
      std::vector<LocalFeatureMatrix> images;
      for (int i = 0; i < n; ++i) {
        const auto v = unit_rows(size_t(s.features), s.dim, rng);
        images.push_back(Eigen::Map<const LocalFeatureMatrix>(v.data(), s.features, s.dim));
      }
      // The steps of asmk_score_matrix, timed one by one.
      double t_quant = 0, t_agg = 0;
      std::vector<AggregatedImage> db(static_cast<size_t>(n)), queries(static_cast<size_t>(n));
      for (int i = 0; i < n; ++i) {
        auto t = std::chrono::steady_clock::now();
        const auto ids = nearest_centroids(cb, images[size_t(i)].data(), s.features, 5, s.threads);
        t_quant += since(t);
        t = std::chrono::steady_clock::now();
        std::vector<int32_t> first(static_cast<size_t>(s.features));
        for (int r = 0; r < s.features; ++r) first[size_t(r)] = ids[size_t(r) * 5];
        db[size_t(i)] = aggregate_binary(cb, images[size_t(i)].data(), s.features, first, 1);
        queries[size_t(i)] = aggregate_binary(cb, images[size_t(i)].data(), s.features, ids, 5);
        t_agg += since(t);
      }
      auto t = std::chrono::steady_clock::now();
      AsmkInvertedFile ivf(cb);
      for (auto& im : db) ivf.add(im);
      Eigen::MatrixXd scores(n, n);
      for (int q = 0; q < n; ++q) scores.row(q) = ivf.search(queries[size_t(q)], 3.f, 0.f).transpose();
      const double t_scores = since(t);
      const double total = t_quant + t_agg + t_scores;
      std::printf("%8d %12.2f %12.2f %12.2f %12.2f %12.1f %14.0f\n", n, t_quant, t_agg, t_scores, total,
                  1e3 * total / n, double(peak_rss_bytes()) / double(1 << 20));
      std::fflush(stdout);
    }
    return 0;
  });
}

}  // namespace r3::bench
