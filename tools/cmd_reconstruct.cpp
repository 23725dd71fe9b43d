// `regist3r reconstruct`: unordered images in, cameras and a dense point cloud out.
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "model/network_from_checkpoint.h"
#include "pipeline/image_io.h"
#include "pipeline/reconstruction.h"
#include "pipeline/reconstruction_output.h"
#include "runtime/context.h"
#include "tools/args.h"
#include "tools/command.h"
#include "tools/host_memory.h"

namespace r3::tools {
namespace {

const char* kUsage =
    "usage: regist3r reconstruct --images DIR|FILE... --dust3r MODEL [--regist3r MODEL] --output DIR\n"
    "         [--size 512|224] [--tree mst|spt] [--compress K] [--root I] [--batch N]\n"
    "         [--conf-feedback aware|constant] [--focal F] [--min-conf C] [--max-points N]\n"
    "         [--no-consistent-shape] [--overwrite] [--quiet] [--device D] [--weights auto|f32|f16]\n"
    "  --images     a folder (files in code-point order) or image files (jpg, png, webp, tif, bmp)\n"
    "  --dust3r     DUSt3R checkpoint (.pth, .safetensors or Hugging Face folder): affinity + bootstrap\n"
    "  --regist3r   Regist3R checkpoint; without it every image is registered with the DUSt3R-dagger\n"
    "               baseline (DUSt3R on parent/child, then a confidence-weighted similarity)\n"
    "  --size       512 (long side, default) or 224 (square crops)\n"
    "  --tree       mst (default) or spt; --compress K depth-compression passes (default 0)\n"
    "  --root       root image index (default: argmax of the affinity's column sums)\n"
    "  --batch      images per network call: encoder passes, reference sides, registrations (default:\n"
    "               measured for this device by `regist3r tune`, else 8)\n"
    "  --conf-feedback  aware (c/(1+c), default) or constant (ones: the paper's ablation)\n"
    "  --focal      focal length in pixels at the processed resolution (default: Weiszfeld estimate)\n"
    "  --min-conf   raw confidence threshold for PnP and the exported points (default 6)\n"
    "  --max-points subsample the exported point cloud (default: all)\n"
    "  --weights    device storage of the weight matrices: auto (default: f16 where the device reads\n"
    "               float16 texel buffers), f32 (the reference computation) or f16; accumulation is fp32\n";

int run_reconstruct(const std::vector<std::string>& argv) {
  Args a(argv, {"help", "overwrite", "quiet", "no-consistent-shape"},
         {"images", "dust3r", "regist3r", "output", "size", "tree", "compress", "root", "batch", "conf-feedback",
          "focal", "min-conf", "max-points", "device", "weights"});
  if (a.flag("help")) {
    std::printf("%s", kUsage);
    return 0;
  }
  const auto t_start = std::chrono::steady_clock::now();
  std::vector<std::string> inputs = a.all("images");
  for (auto& p : a.positional()) inputs.push_back(p);
  if (inputs.empty()) throw Error("missing --images");
  const std::string output = a.required("output");
  const bool overwrite = a.flag("overwrite");
  check_output_dir(output, overwrite);

  ReconstructionOptions opt;
  opt.size = a.get_int("size", 512);
  opt.consistent_shape = !a.flag("no-consistent-shape");
  opt.tree = parse_tree_type(a.get_or("tree", "mst"));
  opt.compress = a.get_int("compress", 0);
  if (opt.compress < 0) throw Error("--compress must be >= 0");
  opt.root = a.get_int("root", -1);
  opt.batch = a.get_int("batch", 0);
  if (a.get("batch") && opt.batch < 1) throw Error("--batch must be >= 1, got " + std::to_string(opt.batch));
  const std::string fb = a.get_or("conf-feedback", "aware");
  if (fb != "aware" && fb != "constant") throw Error("--conf-feedback must be aware or constant, got '" + fb + "'");
  opt.conf_feedback = fb == "aware" ? ConfFeedback::Aware : ConfFeedback::Constant;
  if (a.get("focal")) opt.focal_px = a.get_double("focal", 0);
  opt.min_conf = a.get_double("min-conf", 6.0);
  const int max_points = a.get_int("max-points", 0);
  if (max_points < 0) throw Error("--max-points must be >= 0");

  const auto paths = resolve_image_inputs(inputs);
  Progress progress(a.flag("quiet"));
  progress.begin("checkpoints");
  auto dust3r_model = load_model(a.required("dust3r"));
  if (dust3r_model.config.kind != ModelDescription::Kind::DUSt3R)
    throw Error(a.required("dust3r") + " is a Regist3R checkpoint; --dust3r needs a DUSt3R one");
  std::unique_ptr<LoadedModel> regist3r_model;
  if (a.get("regist3r")) {
    regist3r_model = std::make_unique<LoadedModel>(load_model(*a.get("regist3r")));
    if (regist3r_model->config.kind != ModelDescription::Kind::Regist3R)
      throw Error(*a.get("regist3r") + " is a DUSt3R checkpoint; --regist3r needs a Regist3R one");
    const auto &d = dust3r_model.config, &r = regist3r_model->config;
    if (d.enc_embed_dim != r.enc_embed_dim || d.enc_depth != r.enc_depth || d.patch_size != r.patch_size)
      throw Error("model sizes do not match: DUSt3R encoder " + std::to_string(d.enc_depth) + "x" +
                  std::to_string(d.enc_embed_dim) + ", Regist3R encoder " + std::to_string(r.enc_depth) + "x" +
                  std::to_string(r.enc_embed_dim));
    opt.shared_target_encoder = same_target_encoder(dust3r_model.lookup(), regist3r_model->lookup(), d);
  }
  progress.end();

  ContextOptions copt;
  copt.device = a.get_or("device", "");
  Context ctx(copt);
  const WeightStorage storage = parse_weight_storage(a.get_or("weights", "auto"), ctx);
  Dust3rNetwork dust3r(ctx, dust3r_model.config, dust3r_model.lookup(), std::getenv("R3_DW") ? parse_weight_storage(std::getenv("R3_DW"), ctx) : storage);
  std::unique_ptr<Regist3RNetwork> regist3r;
  if (regist3r_model)
    regist3r = std::make_unique<Regist3RNetwork>(ctx, regist3r_model->config, regist3r_model->lookup(), storage);

  // Per network stage wall times (each stage submitted on its own) for the summary.
  dust3r.set_stage_timing(true);
  if (regist3r) regist3r->set_stage_timing(true);
  auto rec = reconstruct(paths, dust3r, regist3r.get(), opt, progress);

  progress.begin("export");
  OutputOptions oo;
  oo.min_conf = opt.min_conf;
  oo.max_points = size_t(max_points);
  oo.overwrite = overwrite;
  oo.settings = {{"dust3r", a.required("dust3r")},
                 {"regist3r", a.get_or("regist3r", "")},
                 {"mode", regist3r ? "regist3r" : "dust3r-dagger"},
                 {"size", std::to_string(opt.size)},
                 {"tree", tree_type_name(opt.tree)},
                 {"compress", std::to_string(opt.compress)},
                 {"root", std::to_string(rec.tree.root)},
                 {"batch", std::to_string(rec.batch)},
                 {"conf_feedback", fb},
                 {"min_conf", a.get_or("min-conf", "6")},
                 {"weights", weight_storage_name(storage)},
                 {"device", ctx.info().name}};
  write_reconstruction(rec, output, oo);
  progress.end();

  int failed = 0;
  for (auto& p : rec.poses) failed += !p.ok;
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  if (!a.flag("quiet")) {
    std::fprintf(stderr, "\n%-14s %10s\n", "stage", "seconds");
    for (auto& t : progress.times()) std::fprintf(stderr, "%-14s %10.2f\n", t.stage.c_str(), t.seconds);
    std::fprintf(stderr, "%-14s %10.2f\n", "total", total);
    std::fprintf(stderr, "\n%-28s %10s\n", "network stage", "seconds");
    std::vector<std::pair<std::string, NetworkBase*>> nets = {{"DUSt3R", &dust3r}};
    if (regist3r) nets.push_back({"Regist3R", regist3r.get()});
    for (auto& [net_name, net] : nets) {
      for (auto& [stage, ms] : net->stage_ms())
        std::fprintf(stderr, "%-28s %10.2f\n", (net_name + " " + stage).c_str(), ms / 1e3);
      std::fprintf(stderr, "%-28s %10.2f  (%zu uploads)\n", (net_name + " weight uploads").c_str(),
                   net->weights().upload_seconds(), net->weights().upload_count());
    }
    std::fprintf(stderr, "\n%zu images, root %d (%s), focal %.2f px%s, %d PnP failure(s); %.1f views/min\n",
                 rec.images.size(), rec.tree.root, rec.images[size_t(rec.tree.root)].name.c_str(), rec.focal_px,
                 rec.focal_estimated ? " (estimated)" : "", failed, 60.0 * double(rec.images.size()) / total);
    std::fprintf(stderr, "device %s, %s weights; peak device memory %.0f MiB of %.0f MiB, peak host RSS %.0f MiB\n",
                 ctx.info().name.c_str(), weight_storage_name(storage), double(ctx.peak_allocated_bytes()) / double(1 << 20),
                 double(ctx.heap_budget()) / double(1 << 20), double(peak_rss_bytes()) / double(1 << 20));
    if (rec.flops_saved > 0)
      std::fprintf(stderr, "work saved against the official pipeline: %.1f GFLOP (encoding once, reusing reference sides)\n",
                   rec.flops_saved * 1e-9);
    std::fprintf(stderr, "wrote %s\n", output.c_str());
  }
  return 0;
}

}  // namespace
}  // namespace r3::tools

R3_COMMAND("reconstruct", "unordered images in, cameras and a dense point cloud out", r3::tools::run_reconstruct);
