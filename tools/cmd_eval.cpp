// regist3r eval --pred DIR_OR_MODEL --gt GT [...]: the paper's pose metrics
// (RRA, RTA, mAA@30), the ATE and the point-cloud Acc / Comp of a
// reconstruction (ours or any COLMAP model) against a ground truth.
#include <cstdio>
#include <fstream>

#include "core/error.h"
#include "pipeline/evaluation/evaluation.h"
#include "tools/command.h"
#include "tools/flag_set.h"

namespace r3::tools {
namespace {

struct EvalSettings {
  std::string pred, gt, gt_format = "auto", points, pred_points, json;
  bool no_points = false;
  EvaluationOptions options;
};

using Flag = FlagSpec<EvalSettings>;

const FlagSet<EvalSettings>& eval_flags() {
  static const FlagSet<EvalSettings> flags(
      "eval", "",
      "Scores a reconstruction against ground truth: RRA@5/10/15/30, RTA@5/10/15/30 and mAA@30 over all image "
      "pairs, the ATE of the camera centres after a similarity alignment, and Acc / Comp of the point clouds "
      "after that alignment refined by ICP. Images are matched by file-name stem, case-insensitive; evaluated "
      "images without a predicted pose count as failures in every metric and are listed. The README's `eval` "
      "section defines every metric.",
      {Flag{"pred", "DIR", "",
            "the prediction: a `reconstruct` output folder (scene.safetensors, or cameras.json with points.ply) or "
            "a COLMAP model folder, text or binary (a folder with sparse/0/ is read there)",
            [](EvalSettings& s, const std::string& v) { s.pred = v; }, "", true},
       Flag{"gt", "GT", "",
            "the ground truth: a COLMAP model folder, a cameras.json (or a folder with one), a 7-Scenes sequence "
            "folder (frame-XXXXXX.pose.txt/.depth.png) or a DTU scan folder (Cameras/*_cam.txt or "
            "Calibration/cal18/pos_*.txt, STL/stlXXX_total.ply)",
            [](EvalSettings& s, const std::string& v) { s.gt = v; }, "", true},
       Flag{"gt-format", "F", "auto", "the ground truth's format: auto, colmap, cameras-json, 7scenes or dtu",
            [](EvalSettings& s, const std::string& v) { s.gt_format = v; }, "gt_format"},
       Flag{"points", "GT_CLOUD.ply", "",
            "reference point cloud (binary little-endian PLY, float or double x, y, z) instead of the ground truth's own (COLMAP points3D, "
            "DTU STL, 7-Scenes depth maps)",
            [](EvalSettings& s, const std::string& v) { s.points = v; }},
       Flag{"pred-points", "CLOUD.ply", "",
            "predicted point cloud (binary little-endian PLY) instead of the prediction's own (our pointmaps above "
            "--min-conf, or the COLMAP points3D)",
            [](EvalSettings& s, const std::string& v) { s.pred_points = v; }},
       Flag{"no-points", "", "", "poses only: no point-cloud metrics",
            [](EvalSettings& s, const std::string&) { s.no_points = true; }},
       Flag{"min-conf", "C", "6", "raw confidence threshold for the points of our pointmaps (as reconstruct's)",
            [](EvalSettings& s, const std::string& v) { s.options.min_conf = parse_double(v); }, "min_conf"},
       Flag{"voxel", "SIZE|auto|off", "auto",
            "voxel edge, ground-truth units, to which both clouds are downsampled before ICP and Acc / Comp; auto: "
            "the ground-truth cloud's bounding-box diagonal / 500",
            [](EvalSettings& s, const std::string& v) {
              if (v == "auto") s.options.voxel_size = 0;
              else if (v == "off") s.options.voxel_size = -1;
              else {
                s.options.voxel_size = parse_double(v);
                if (!(s.options.voxel_size > 0)) throw Error("'" + v + "' must be a positive size, auto or off");
              }
            },
            "voxel_size"},
       Flag{"icp-threshold", "D", "auto",
            "ICP pairs nearest neighbours closer than D (ground-truth units); auto: the ground-truth diagonal / 50",
            [](EvalSettings& s, const std::string& v) {
              s.options.icp_threshold = v == "auto" ? 0 : parse_double(v);
              if (v != "auto" && !(s.options.icp_threshold > 0)) throw Error("'" + v + "' must be positive or auto");
            },
            "icp_threshold"},
       Flag{"icp-iterations", "N", "30", "at most N ICP iterations; 0: the camera alignment alone",
            [](EvalSettings& s, const std::string& v) { s.options.icp_iterations = parse_int(v); }, "icp_iterations"},
       Flag{"icp-tolerance", "T", "1e-6",
            "ICP stops when the inlier count is unchanged and the inlier RMSE changed by at most T relative",
            [](EvalSettings& s, const std::string& v) { s.options.icp_tolerance = parse_double(v); }, "icp_tolerance"},
       Flag{"depth-stride", "K", "2", "7-Scenes: back-project every K-th depth pixel along each axis",
            [](EvalSettings& s, const std::string& v) { s.options.depth_stride = parse_int(v); }, "depth_stride"},
       Flag{"json", "OUT.json", "",
            "also write every metric with its definition, the counts, the matching and the alignments as JSON",
            [](EvalSettings& s, const std::string& v) { s.json = v; }}});
  return flags;
}

int run_eval(const std::vector<std::string>& argv) {
  const auto& flags = eval_flags();
  EvalSettings s;
  const auto parsed = flags.parse(argv, s);
  if (parsed.help) {
    std::printf("%s", flags.usage().c_str());
    return 0;
  }
  if (!parsed.positional.empty()) throw Error("unexpected argument '" + parsed.positional[0] + "'");
  return flags.run([&] {
    s.options.check();
    const GroundTruthFormat format = parse_ground_truth_format(s.gt_format);
    const Prediction pred = read_prediction(s.pred, s.options.min_conf, s.pred_points, !s.no_points);
    const GroundTruth gt = read_ground_truth(s.gt, format, s.points, !s.no_points);
    EvaluationReport report = evaluate(pred, gt, s.options);
    if (s.no_points) report.cloud.skipped = "not requested (--no-points)";
    std::printf("%s", report_table(report, s.options).c_str());
    if (!s.json.empty()) {
      std::ofstream f(s.json, std::ios::trunc);
      if (!f) throw Error("cannot open " + s.json + " for writing");
      f << report_json(report, s.options).dump(2) << '\n';
      f.flush();
      if (!f) throw Error("write failed: " + s.json);
    }
    return 0;
  });
}

}  // namespace
}  // namespace r3::tools

R3_COMMAND("eval", "score a reconstruction against ground truth: RRA/RTA/mAA, ATE, Acc/Comp", r3::tools::run_eval);
