#include "pipeline/geometry/k_medoids.h"

#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "core/error.h"

namespace r3 {
namespace {

// Per point: its nearest and second-nearest medoid (indices into medoids) and
// their distances.
struct Nearest {
  std::vector<int> near, second;
  std::vector<double> d_near, d_second;
};

Nearest nearest_medoids(const Eigen::MatrixXd& d, const std::vector<int>& medoids) {
  const int n = int(d.rows()), k = int(medoids.size());
  constexpr double kInf = std::numeric_limits<double>::infinity();
  Nearest nr{std::vector<int>(size_t(n), -1), std::vector<int>(size_t(n), -1), std::vector<double>(size_t(n), kInf),
             std::vector<double>(size_t(n), kInf)};
  for (int o = 0; o < n; ++o)
    for (int i = 0; i < k; ++i) {
      const double v = d(o, medoids[size_t(i)]);
      if (v < nr.d_near[size_t(o)]) {
        nr.second[size_t(o)] = nr.near[size_t(o)];
        nr.d_second[size_t(o)] = nr.d_near[size_t(o)];
        nr.near[size_t(o)] = i;
        nr.d_near[size_t(o)] = v;
      } else if (v < nr.d_second[size_t(o)]) {
        nr.second[size_t(o)] = i;
        nr.d_second[size_t(o)] = v;
      }
    }
  return nr;
}

// Loss change of removing medoid i alone (its points move to their second
// nearest); with k = 1 there is no second medoid, and removal is never chosen
// without a replacement (the candidate takes every point, see faster_pam).
std::vector<double> removal_loss(const Nearest& nr, int k) {
  std::vector<double> loss(size_t(k), 0.0);
  if (k == 1) return loss;
  for (size_t o = 0; o < nr.near.size(); ++o) loss[size_t(nr.near[o])] += nr.d_second[o] - nr.d_near[o];
  return loss;
}

}  // namespace

double k_medoids_loss(const Eigen::MatrixXd& d, const std::vector<int>& medoids) {
  double loss = 0;
  for (Eigen::Index o = 0; o < d.rows(); ++o) {
    double best = std::numeric_limits<double>::infinity();
    for (int m : medoids) best = std::min(best, d(o, m));
    loss += best;
  }
  return loss;
}

KMedoids faster_pam(const Eigen::MatrixXd& d, int k, const KMedoidsOptions& options) {
  const int n = int(d.rows());
  if (n == 0 || d.cols() != n)
    throw Error("k-medoids: the distance matrix must be square and non-empty, got " + std::to_string(d.rows()) + "x" +
                std::to_string(d.cols()));
  if (k < 1 || k > n) throw Error("k-medoids: k = " + std::to_string(k) + " must be in 1.." + std::to_string(n));
  if (!d.allFinite()) throw Error("k-medoids: the distance matrix has non-finite entries");

  // Random distinct initial medoids: a seeded partial Fisher-Yates shuffle
  // (modulo rather than std::uniform_int_distribution, whose mapping differs
  // between standard libraries).
  std::mt19937_64 rng(options.seed);
  std::vector<int> perm(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) perm[size_t(i)] = i;
  for (int i = 0; i < k; ++i) {
    const int j = i + int(rng() % uint64_t(n - i));
    std::swap(perm[size_t(i)], perm[size_t(j)]);
  }
  KMedoids result;
  result.medoids.assign(perm.begin(), perm.begin() + k);
  std::vector<char> is_medoid(static_cast<size_t>(n), 0);
  for (int m : result.medoids) is_medoid[size_t(m)] = 1;

  Nearest nr = nearest_medoids(d, result.medoids);
  std::vector<double> removal = removal_loss(nr, k);
  // Eager: sweep the candidates cyclically, swap as soon as one improves, stop
  // after a full sweep without a swap. A tiny relative tolerance keeps
  // rounding from swapping back and forth between equal configurations.
  double scale = 0;
  for (int o = 0; o < n; ++o) scale = std::max(scale, std::abs(nr.d_near[size_t(o)]));
  const double tolerance = 1e-12 * std::max(1.0, scale) * n;
  int last_swap = -1;
  bool converged = false;
  for (int pass = 0; pass < options.max_passes && !converged; ++pass) {
    result.passes = pass + 1;
    bool swapped = false;
    for (int c = 0; c < n && !converged; ++c) {
      if (c == last_swap) {  // a full sweep since the last swap
        converged = true;
        break;
      }
      if (is_medoid[size_t(c)]) continue;
      std::vector<double> delta = removal;
      double shared = 0;  // points that move to c whichever medoid leaves
      for (int o = 0; o < n; ++o) {
        const double doc = d(o, c), dn = nr.d_near[size_t(o)];
        const int i = nr.near[size_t(o)];
        if (doc < dn) {
          shared += doc - dn;
          delta[size_t(i)] += dn - (k == 1 ? dn : nr.d_second[size_t(o)]);
        } else if (k > 1 && doc < nr.d_second[size_t(o)]) {
          delta[size_t(i)] += doc - nr.d_second[size_t(o)];
        } else if (k == 1) {
          delta[size_t(i)] += doc - dn;  // the only medoid leaves: o goes to c
        }
      }
      int best = 0;
      for (int i = 1; i < k; ++i)
        if (delta[size_t(i)] < delta[size_t(best)]) best = i;
      if (delta[size_t(best)] + shared < -tolerance) {
        is_medoid[size_t(result.medoids[size_t(best)])] = 0;
        result.medoids[size_t(best)] = c;
        is_medoid[size_t(c)] = 1;
        nr = nearest_medoids(d, result.medoids);
        removal = removal_loss(nr, k);
        last_swap = c;
        swapped = true;
        ++result.swaps;
      }
    }
    if (!swapped) converged = true;
  }
  nr = nearest_medoids(d, result.medoids);
  result.assignment = nr.near;
  result.loss = k_medoids_loss(d, result.medoids);
  return result;
}

}  // namespace r3
