// `regist3r bench eval`: the point-cloud metrics at scale. A cloud of N points
// sampled on the synthetic room's surfaces (walls and spheres), and a copy
// moved by a known similarity with noise, scored through the whole `eval`
// path (camera alignment, voxel downsampling, ICP, Acc / Comp); and the two
// k-d trees at hand, ours (KdTree3) and nanoflann's, timed on the same
// exact nearest-neighbour queries on one core, with their answers compared.
#include <nanoflann.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>

#include "core/error.h"
#include "pipeline/evaluation/evaluation.h"
#include "pipeline/evaluation/synthetic_scene.h"
#include "pipeline/geometry/kd_tree3.h"
#include "tools/bench/bench.h"
#include "tools/flag_set.h"

namespace r3::bench {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Uniform samples on the room's six walls and its spheres (by area), deterministic.
std::vector<Eigen::Vector3f> sample_room_surfaces(size_t n, uint64_t seed) {
  const SyntheticScene scene = SyntheticScene::make_default();
  const Eigen::Vector3d lo = scene.box_min, hi = scene.box_max, ext = hi - lo;
  std::vector<double> areas;
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) areas.push_back(ext[(axis + 1) % 3] * ext[(axis + 2) % 3]);
  for (const auto& s : scene.spheres) areas.push_back(4 * M_PI * s.radius * s.radius);
  std::discrete_distribution<int> pick(areas.begin(), areas.end());
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> g(0, 1);
  std::vector<Eigen::Vector3f> out(n);
  for (auto& p : out) {
    const int k = pick(rng);
    if (k < 6) {
      const int axis = k / 2;
      Eigen::Vector3d x;
      x[axis] = k % 2 ? hi[axis] : lo[axis];
      x[(axis + 1) % 3] = lo[(axis + 1) % 3] + u(rng) * ext[(axis + 1) % 3];
      x[(axis + 2) % 3] = lo[(axis + 2) % 3] + u(rng) * ext[(axis + 2) % 3];
      p = x.cast<float>();
    } else {
      const auto& s = scene.spheres[size_t(k - 6)];
      const Eigen::Vector3d d = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
      p = (s.center + s.radius * d).cast<float>();
    }
  }
  return out;
}

struct CloudAdaptor {
  const std::vector<Eigen::Vector3f>& pts;
  size_t kdtree_get_point_count() const { return pts.size(); }
  float kdtree_get_pt(size_t i, size_t d) const { return pts[i][int(d)]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};
using NanoTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, CloudAdaptor>, CloudAdaptor, 3, uint32_t>;

struct EvalBenchSettings {
  size_t points = 5'000'000;
  size_t queries = 0;  // 0: as many as points
  std::string voxel = "auto";
  bool skip_trees = false;
};

int eval_bench(const std::vector<std::string>& argv) {
  using Flag = tools::FlagSpec<EvalBenchSettings>;
  const tools::FlagSet<EvalBenchSettings> flags(
      "bench eval", "",
      "Times the point-cloud part of `regist3r eval` on N points per cloud, and our k-d tree against nanoflann's.",
      {Flag{"points", "N", "5000000", "points in each cloud",
            [](EvalBenchSettings& s, const std::string& v) { s.points = tools::parse_count(v); }},
       Flag{"queries", "Q", "N", "nearest-neighbour queries in the k-d tree comparison",
            [](EvalBenchSettings& s, const std::string& v) { s.queries = tools::parse_count(v); }},
       Flag{"voxel", "SIZE|auto|off", "auto", "as `eval --voxel`",
            [](EvalBenchSettings& s, const std::string& v) { s.voxel = v; }},
       Flag{"skip-trees", "", "", "leave the k-d tree comparison out",
            [](EvalBenchSettings& s, const std::string&) { s.skip_trees = true; }}});
  EvalBenchSettings s;
  const auto parsed = flags.parse(argv, s);
  if (parsed.help) {
    std::printf("%s", flags.usage().c_str());
    return 0;
  }
  if (s.points < 10) throw Error("--points must be at least 10");
  const size_t nq = s.queries ? s.queries : s.points;

  auto t = Clock::now();
  const std::vector<Eigen::Vector3f> gt = sample_room_surfaces(s.points, 1);
  std::vector<Eigen::Vector3f> queries = sample_room_surfaces(nq, 2);
  std::printf("sampled 2 x %zu points in %.2f s\n", s.points, seconds_since(t));

  if (!s.skip_trees) {
    std::printf("\nk-d trees, %zu points, %zu exact nearest-neighbour queries, one thread:\n", gt.size(), nq);
    t = Clock::now();
    const KdTree3 ours(gt);
    const double ours_build = seconds_since(t);
    t = Clock::now();
    std::vector<double> d_ours(nq);
    for (size_t i = 0; i < nq; ++i) ours.nearest(queries[i], &d_ours[i]);
    const double ours_query = seconds_since(t);
    const CloudAdaptor adaptor{gt};
    t = Clock::now();
    NanoTree nano(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(12));
    const double nano_build = seconds_since(t);
    t = Clock::now();
    std::vector<float> d_nano(nq);
    for (size_t i = 0; i < nq; ++i) {
      uint32_t idx;
      nano.knnSearch(queries[i].data(), 1, &idx, &d_nano[i]);
    }
    const double nano_query = seconds_since(t);
    size_t differ = 0;
    for (size_t i = 0; i < nq; ++i)
      differ += std::abs(std::sqrt(d_ours[i]) - std::sqrt(double(d_nano[i]))) > 1e-5 * (1 + std::sqrt(d_ours[i]));
    std::printf("  %-28s build %6.2f s  queries %6.2f s (%.2f us each)\n", "ours (KdTree3, leaf 12)", ours_build,
                ours_query, 1e6 * ours_query / double(nq));
    std::printf("  %-28s build %6.2f s  queries %6.2f s (%.2f us each)\n", "nanoflann 1.4.3 (leaf 12)", nano_build,
                nano_query, 1e6 * nano_query / double(nq));
    std::printf("  nearest distances that differ by more than 1e-5 relative: %zu\n", differ);
  }

  // The whole eval path: cameras on a ring give the alignment, the prediction is
  // the ground truth under a known similarity, with 2 mm of noise (units: metres).
  const auto world_from_cams = synthetic_camera_ring(8, 1.2, 0.2, Eigen::Vector3d::Zero());
  Similarity3d pred_from_gt;
  pred_from_gt.scale = 0.37;
  pred_from_gt.rotation = Eigen::AngleAxisd(0.9, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  pred_from_gt.translation = Eigen::Vector3d(3, -1, 2);
  GroundTruth g;
  Prediction p;
  g.cameras.path = "synthetic ground truth";
  p.cameras.path = "synthetic prediction";
  g.cameras.format = p.cameras.format = "synthetic";
  for (size_t i = 0; i < world_from_cams.size(); ++i) {
    const std::string name = "view" + std::to_string(i) + ".png";
    const Rigid3d cam_from_world = world_from_cams[i].inverse();
    g.cameras.images.push_back({name, cam_from_world, true, ""});
    // cam_from_pred = cam_from_gt * gt_from_pred, the camera's scale carried by the translation.
    Rigid3d c;
    c.rotation = cam_from_world.rotation * pred_from_gt.rotation.transpose();
    c.translation = pred_from_gt.scale * cam_from_world.translation - c.rotation * pred_from_gt.translation;
    p.cameras.images.push_back({name, c, true, ""});
  }
  g.cloud.description = "room surfaces, " + std::to_string(gt.size()) + " points";
  g.cloud.points = gt;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0, 0.002);
  p.cloud.points.resize(queries.size());
  for (size_t i = 0; i < queries.size(); ++i)
    p.cloud.points[i] =
        (pred_from_gt * (queries[i].cast<double>() + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)))).cast<float>();
  p.cloud.description = "room surfaces moved by a known similarity, 2 mm noise";
  queries.clear();
  queries.shrink_to_fit();
  EvaluationOptions opt;
  opt.voxel_size = s.voxel == "auto" ? 0 : s.voxel == "off" ? -1 : tools::parse_double(s.voxel);
  t = Clock::now();
  const EvaluationReport r = evaluate(p, g, opt);
  const double total = seconds_since(t);
  std::printf("\nwhole eval path, %zu predicted and %zu ground-truth points (voxel %s):\n", p.cloud.points.size(),
              gt.size(), s.voxel.c_str());
  std::printf("%s", report_table(r, opt).c_str());
  std::printf("total %.2f s (poses, alignment, downsampling, ICP, Acc / Comp)\n", total);
  return 0;
}

}  // namespace

int run_eval_bench(const std::vector<std::string>& argv) { return eval_bench(argv); }

}  // namespace r3::bench
