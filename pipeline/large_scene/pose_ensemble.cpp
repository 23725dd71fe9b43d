#include "pipeline/large_scene/pose_ensemble.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>

#include <Eigen/Eigenvalues>

#include "core/error.h"
#include "pipeline/geometry/rotation_averaging.h"

namespace r3 {
namespace {

int max_depth_of(const std::vector<EnsembleRun>& runs) {
  int m = 0;
  for (const auto& run : runs)
    for (size_t i = 0; i < run.depth.size(); ++i)
      if (run.has_pose[i]) m = std::max(m, run.depth[i]);
  return m;
}

void check_runs(const std::vector<EnsembleRun>& runs) {
  if (runs.empty()) throw Error("pose ensemble: no runs");
  const size_t n = runs[0].has_pose.size();
  for (size_t k = 0; k < runs.size(); ++k) {
    const auto& run = runs[k];
    if (run.has_pose.size() != n || run.world_from_cam.size() != n || run.depth.size() != n)
      throw Error("pose ensemble: run " + std::to_string(k) + " does not have " + std::to_string(n) +
                  " images (poses, flags and depths)");
    for (size_t i = 0; i < n; ++i) {
      if (!run.has_pose[i]) continue;
      if (run.depth[i] < 0)
        throw Error("pose ensemble: image " + std::to_string(i) + " has a pose but depth " +
                    std::to_string(run.depth[i]) + " in run " + std::to_string(k));
      if (!run.world_from_cam[i].rotation.allFinite() || !run.world_from_cam[i].translation.allFinite())
        throw Error("pose ensemble: image " + std::to_string(i) + " has a non-finite pose in run " + std::to_string(k));
    }
  }
}

Rigid3d mapped_pose(const Similarity3d& s, const Rigid3d& p) {
  return {s.rotation * p.rotation, s * p.translation};
}

// The similarity taking run k's cameras onto the global ones (images posed in
// both), minimising the translation terms (weighted Umeyama) when at least 3
// non-collinear centres are shared, else the rotation terms (weighted mean of
// R_i R_ki^T) with the least-squares scale. Empty when nothing is shared.
std::optional<Similarity3d> fit_sequence(const EnsembleRun& run, const std::vector<double>& w,
                                         const std::vector<char>& has_pose, const std::vector<Rigid3d>& global) {
  std::vector<Eigen::Vector3d> src, dst;
  std::vector<Eigen::Matrix3d> rel;
  std::vector<double> ws;
  for (size_t i = 0; i < has_pose.size(); ++i) {
    if (!has_pose[i] || !run.has_pose[i]) continue;
    src.push_back(run.world_from_cam[i].translation);
    dst.push_back(global[i].translation);
    rel.push_back(global[i].rotation * run.world_from_cam[i].rotation.transpose());
    ws.push_back(w[i]);
  }
  if (src.empty()) return std::nullopt;
  double total = 0;
  Eigen::Vector3d ms = Eigen::Vector3d::Zero(), md = Eigen::Vector3d::Zero();
  for (size_t j = 0; j < src.size(); ++j) {
    total += ws[j];
    ms += ws[j] * src[j];
    md += ws[j] * dst[j];
  }
  ms /= total;
  md /= total;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (size_t j = 0; j < src.size(); ++j) cov += ws[j] * (src[j] - ms) * (src[j] - ms).transpose();
  const Eigen::Vector3d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvalues();  // ascending
  if (src.size() >= 3 && ev(1) > 1e-12 * std::max(ev(2), 1e-300)) return umeyama_weighted(src, dst, ws);
  Similarity3d s;
  s.rotation = weighted_rotation_mean(rel, ws);
  double num = 0, den = 0;
  for (size_t j = 0; j < src.size(); ++j) {
    num += ws[j] * (dst[j] - md).dot(s.rotation * (src[j] - ms));
    den += ws[j] * (src[j] - ms).squaredNorm();
  }
  s.scale = den > 0 && num > 0 ? num / den : 1.0;
  s.translation = md - s.scale * (s.rotation * ms);
  return s;
}

}  // namespace

double ensemble_weight(int depth, int max_depth, double decay) {
  return max_depth > 0 ? std::exp(-decay * double(depth) / double(max_depth)) : 1.0;
}

double pose_ensemble_objective(const std::vector<EnsembleRun>& runs, const std::vector<char>& has_pose,
                               const std::vector<Rigid3d>& global, const std::vector<Similarity3d>& sims,
                               const PoseEnsembleOptions& opt, const std::vector<char>& used) {
  const int max_depth = max_depth_of(runs);
  double f = 0;
  for (size_t k = 0; k < runs.size(); ++k)
    for (size_t i = 0; i < has_pose.size(); ++i) {
      if (!used.empty() && !used[k]) continue;
      if (!has_pose[i] || !runs[k].has_pose[i]) continue;
      const double w = ensemble_weight(runs[k].depth[i], max_depth, opt.depth_decay);
      const Rigid3d m = mapped_pose(sims[k], runs[k].world_from_cam[i]);
      f += w * (so3_log(global[i].rotation.transpose() * m.rotation).squaredNorm() +
                (global[i].translation - m.translation).squaredNorm());
    }
  return f;
}

PoseEnsemble solve_pose_ensemble(const std::vector<EnsembleRun>& runs, const PoseEnsembleOptions& opt) {
  check_runs(runs);
  const size_t n = runs[0].has_pose.size(), K = runs.size();
  PoseEnsemble e;
  e.world_from_run.assign(K, Similarity3d{});
  e.used.assign(K, 0);
  e.used[0] = 1;
  if (K == 1) {
    e.has_pose = runs[0].has_pose;
    e.world_from_cam = runs[0].world_from_cam;
    for (size_t i = 0; i < n; ++i)
      if (!e.has_pose[i]) e.world_from_cam[i] = Rigid3d{};
    e.converged = true;
    return e;
  }
  const int max_depth = max_depth_of(runs);
  std::vector<std::vector<double>> w(K, std::vector<double>(n, 0.0));
  for (size_t k = 0; k < K; ++k)
    for (size_t i = 0; i < n; ++i)
      if (runs[k].has_pose[i]) w[k][i] = ensemble_weight(runs[k].depth[i], max_depth, opt.depth_decay);

  // Initialisation: run 0's poses; every further run aligned to the poses so
  // far, its images without a global pose yet taken from it; a run that shares
  // nothing yet is tried again after the others.
  e.has_pose = runs[0].has_pose;
  e.world_from_cam.assign(n, Rigid3d{});
  for (size_t i = 0; i < n; ++i)
    if (e.has_pose[i]) e.world_from_cam[i] = runs[0].world_from_cam[i];
  for (bool placed = true; placed;) {
    placed = false;
    for (size_t k = 1; k < K; ++k) {
      if (e.used[k]) continue;
      const auto sim = fit_sequence(runs[k], w[k], e.has_pose, e.world_from_cam);
      if (!sim) continue;
      e.world_from_run[k] = *sim;
      e.used[k] = 1;
      placed = true;
      for (size_t i = 0; i < n; ++i)
        if (!e.has_pose[i] && runs[k].has_pose[i]) {
          e.world_from_cam[i] = mapped_pose(e.world_from_run[k], runs[k].world_from_cam[i]);
          e.has_pose[i] = 1;
        }
    }
  }
  e.initial_objective = e.objective = pose_ensemble_objective(runs, e.has_pose, e.world_from_cam, e.world_from_run, opt, e.used);

  std::vector<Eigen::Matrix3d> rotations;
  std::vector<double> weights;
  for (int it = 0; it < opt.max_iterations; ++it) {
    // The sequences given the global poses (run 0 is the gauge).
    std::vector<Similarity3d> sims = e.world_from_run;
    for (size_t k = 1; k < K; ++k)
      if (e.used[k]) sims[k] = *fit_sequence(runs[k], w[k], e.has_pose, e.world_from_cam);  // shares what it did
    // The images given the sequences.
    std::vector<Rigid3d> global = e.world_from_cam;
    for (size_t i = 0; i < n; ++i) {
      if (!e.has_pose[i]) continue;
      rotations.clear();
      weights.clear();
      Eigen::Vector3d centre = Eigen::Vector3d::Zero();
      double total = 0;
      for (size_t k = 0; k < K; ++k) {
        if (!e.used[k] || !runs[k].has_pose[i]) continue;
        const Rigid3d m = mapped_pose(sims[k], runs[k].world_from_cam[i]);
        rotations.push_back(m.rotation);
        weights.push_back(w[k][i]);
        centre += w[k][i] * m.translation;
        total += w[k][i];
      }
      global[i] = {weighted_rotation_mean(rotations, weights), centre / total};
    }
    const double f = pose_ensemble_objective(runs, e.has_pose, global, sims, opt, e.used);
    const bool lower = f <= e.objective;
    const bool small = !(e.objective - f > opt.relative_tolerance * e.objective);
    if (lower) {
      e.world_from_cam = std::move(global);
      e.world_from_run = std::move(sims);
      e.objective = f;
      ++e.iterations;
    }
    if (small) {
      e.converged = true;
      break;
    }
  }
  return e;
}

}  // namespace r3
