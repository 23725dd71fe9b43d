#include "pipeline/reconstruction_ensemble.h"

#include <algorithm>
#include <numeric>

#include "pipeline/geometry/focal.h"
#include "pipeline/geometry/k_medoids.h"
#include "pipeline/geometry/similarity_alignment.h"
#include "pipeline/large_scene/pose_ensemble.h"

namespace r3 {

std::vector<int> ensemble_roots(const Eigen::MatrixXd& affinity, int k, uint64_t seed, DistancePrecision precision) {
  const int n = int(affinity.rows());
  if (k < 1 || k > n)
    throw InvalidSetting("ensemble", "ensemble size " + std::to_string(k) + " must be between 1 and the " +
                                         std::to_string(n) + " images");
  if (k == 1) return {select_root(affinity)};
  KMedoidsOptions ko;
  ko.seed = seed;
  std::vector<int> roots = faster_pam(registration_distances(affinity, precision), k, ko).medoids;
  const Eigen::VectorXd sums = affinity.colwise().sum().transpose();
  std::sort(roots.begin(), roots.end(), [&](int a, int b) { return sums(a) != sums(b) ? sums(a) > sums(b) : a < b; });
  return roots;
}

void reconstruct_ensemble(Reconstruction& rec, PointmapRegistrar& registrar, const ReconstructionOptions& opt,
                          Progress& progress) {
  const int n = int(rec.images.size());
  const int H = rec.images[0].height, W = rec.images[0].width;
  progress.begin("ensemble roots");
  const std::vector<int> roots = ensemble_roots(rec.affinity, *opt.ensemble, opt.ensemble_seed, distance_precision(opt));
  progress.end();
  const size_t K = roots.size();

  // K registrations, each down its own tree; the encoded images are shared.
  std::vector<RegistrationTree> trees;
  std::vector<RegisteredPointmaps> runs;
  for (size_t k = 0; k < K; ++k) {
    trees.push_back(build_registration_tree(rec.affinity, opt.tree, opt.compress, roots[k], distance_precision(opt)));
    const RegistrationForest forest = forest_from_tree(trees[k]);
    runs.emplace_back(size_t(n));
    registrar.bootstrap(roots[k], bootstrap_partner(forest, roots[k]), runs[k]);
    registrar.register_down(forest, runs[k]);
  }

  // One focal for every run (from run 0's root, the world's camera), PnP in each.
  rec.focal_estimated = !opt.focal_px;
  rec.focal_px = opt.focal_px ? *opt.focal_px : estimate_focal_weiszfeld(runs[0].pts3d[size_t(roots[0])].data(), H, W);
  PnpOptions po;
  po.min_conf = opt.min_conf;
  std::vector<std::vector<PnpResult>> poses;
  progress.begin("PnP", size_t(n) * K);
  for (size_t k = 0; k < K; ++k) {
    std::vector<PointmapView> views;
    for (int i = 0; i < n; ++i) views.push_back({W, H, runs[k].pts3d[size_t(i)], runs[k].conf[size_t(i)], {}});
    poses.push_back(solve_pnp_all(views, rec.focal_px, po));
    progress.advance(size_t(n));
  }
  progress.end();

  progress.begin("ensemble");
  EnsembleSummary summary;
  summary.roots = roots;
  std::vector<EnsembleRun> inputs(K);
  for (size_t k = 0; k < K; ++k) {
    inputs[k].depth = trees[k].depth;
    for (int i = 0; i < n; ++i) {
      const PnpResult& p = poses[k][size_t(i)];
      inputs[k].has_pose.push_back(p.ok ? 1 : 0);
      inputs[k].world_from_cam.push_back(p.ok ? p.world_from_cam : Rigid3d{});
    }
    summary.depth.push_back(trees[k].depth);
    summary.posed.push_back(inputs[k].has_pose);
  }
  PoseEnsembleOptions eo;
  eo.max_iterations = opt.ensemble_iterations;
  const PoseEnsemble solved = solve_pose_ensemble(inputs, eo);
  summary.iterations = solved.iterations;
  summary.converged = solved.converged;
  summary.initial_objective = solved.initial_objective;
  summary.objective = solved.objective;
  summary.used = solved.used;
  for (size_t k = 1; k < K; ++k)
    if (!solved.used[k])
      progress.note("ensemble: run " + std::to_string(k) + " (root " + rec.images[size_t(roots[k])].name +
                    ") shares no posed image with the others and is left out");

  // Per image: the pointmap of the run where it is shallowest (the first such
  // run on ties), mapped into the ensemble's world; the ensemble's pose.
  rec.pts3d = ImageRecords(size_t(n));
  rec.conf = ImageRecords(size_t(n));
  rec.poses.assign(size_t(n), PnpResult{});
  std::vector<int> parent(size_t(n), -1);
  for (int i = 0; i < n; ++i) {
    size_t best = 0;
    for (size_t k = 1; k < K; ++k)
      if (solved.used[k] && trees[k].depth[size_t(i)] < trees[best].depth[size_t(i)]) best = k;
    summary.pointmap_run.push_back(int(best));
    parent[size_t(i)] = trees[best].parent[size_t(i)];
    const auto run_pts3d = runs[best].pts3d[size_t(i)], run_conf = runs[best].conf[size_t(i)];
    std::vector<float> pts3d(run_pts3d.begin(), run_pts3d.end());
    if (best != 0) apply_similarity(solved.world_from_run[best], pts3d);  // run 0 is the identity
    rec.pts3d.set(size_t(i), std::move(pts3d));
    rec.conf.set(size_t(i), run_conf);
    PnpResult& out = rec.poses[size_t(i)];
    out = poses[best][size_t(i)];
    if (K == 1) continue;  // the single run's PnP result as it is (cam_from_world from the solver itself)
    if (solved.has_pose[size_t(i)]) {
      out.ok = true;
      out.reason.clear();
      out.world_from_cam = solved.world_from_cam[size_t(i)];
      out.cam_from_world = out.world_from_cam.inverse();
    } else {
      out.ok = false;
      out.reason = "PnP failed in all " + std::to_string(K) + " runs (run 0: " + poses[0][size_t(i)].reason + ")";
    }
  }
  progress.end();
  // Shallowest parents never form a cycle (each step lowers the depth in the
  // chosen runs), so they make a forest rooted at the used runs' roots.
  std::vector<int> all(static_cast<size_t>(n)), used_roots;
  std::iota(all.begin(), all.end(), 0);
  for (size_t k = 0; k < K; ++k)
    if (solved.used[k]) used_roots.push_back(roots[k]);
  rec.forest = forest_from_parents(parent, used_roots, all);
  rec.tree = std::move(trees[0]);
  rec.world_image = roots[0];
  rec.ensemble = std::move(summary);
}

}  // namespace r3
