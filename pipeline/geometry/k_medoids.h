#pragma once
// K-medoids by FasterPAM (Schubert and Rousseeuw, "Fast and eager k-medoids
// clustering", 2021): the PAM objective (sum over points of the distance to
// their nearest medoid) minimised by eager swaps, each candidate evaluated
// against every medoid at once from the nearest/second-nearest distances.
// The ensemble's K roots are the medoids of D = 1 - affinity.
#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace r3 {

struct KMedoidsOptions {
  uint64_t seed = 0;       // the random initial medoids (std::mt19937_64, so the same on every platform)
  int max_passes = 100;    // passes over the candidates; each pass with a swap may lower the loss
};

struct KMedoids {
  std::vector<int> medoids;     // k distinct point indices
  std::vector<int> assignment;  // per point: the index into `medoids` of its nearest medoid
  double loss = 0;              // sum over points of the distance to the nearest medoid
  int swaps = 0;
  int passes = 0;
};

// `distances` N x N (D(o, m): point o to medoid m; need not be symmetric; the
// diagonal need not be 0). 1 <= k <= N. Deterministic given options.seed.
// Throws r3::Error on a non-square or empty matrix, non-finite distances or k
// out of range.
KMedoids faster_pam(const Eigen::MatrixXd& distances, int k, const KMedoidsOptions& options = {});

// The loss of a medoid set (every point to its nearest medoid).
double k_medoids_loss(const Eigen::MatrixXd& distances, const std::vector<int>& medoids);

}  // namespace r3
