// `regist3r bench model`: the whole forward of DUSt3R or Regist3R with stage
// times, FLOPs, GFLOP/s and peak device memory.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <optional>

#include "model/architecture/flops.h"
#include "model/network_from_checkpoint.h"
#include "model/networks.h"
#include "model/random_weights.h"
#include "runtime/context.h"
#include "tools/bench/bench.h"
#include "tools/bench/bench_model.h"
#include "tools/flag_set.h"
#include "tools/host_memory.h"

namespace r3::bench {
namespace {

double mib(double b) { return b / double(1 << 20); }

// GPU time by kernel kind (the label's first word) and by exact label (shape).
void print_profile(const std::vector<DispatchTiming>& timings) {
  std::map<std::string, std::pair<double, int>> by_kind, by_label;
  double total = 0;
  for (auto& t : timings) {
    const std::string kind = t.label.substr(0, t.label.find(' '));
    by_kind[kind].first += t.ms, ++by_kind[kind].second;
    by_label[t.label].first += t.ms, ++by_label[t.label].second;
    total += t.ms;
  }
  auto print = [&](const char* title, const std::map<std::string, std::pair<double, int>>& m, size_t limit) {
    std::vector<std::pair<std::string, std::pair<double, int>>> v(m.begin(), m.end());
    std::sort(v.begin(), v.end(), [](auto& a, auto& b) { return a.second.first > b.second.first; });
    std::printf("\n%-44s %10s %8s %7s\n", title, "GPU ms", "calls", "share");
    for (size_t i = 0; i < v.size() && i < limit; ++i)
      std::printf("%-44s %10.1f %8d %6.1f%%\n", v[i].first.c_str(), v[i].second.first, v[i].second.second,
                  100.0 * v[i].second.first / std::max(total, 1e-9));
  };
  std::printf("\nprofile: %zu dispatches, %.1f ms of GPU time\n", timings.size(), total);
  print("kernel kind", by_kind, 40);
  print("slowest dispatch labels (all calls)", by_label, 25);
}

struct ModelBenchSettings {
  std::string arch = "regist3r";
  int width = 512, height = 384;
  int batch = 1, reps = 1;
  bool random = false, profile = false;
  std::optional<std::string> model;
  std::string device, weights = "auto";

  void check() const {
    if (arch != "regist3r" && arch != "dust3r")
      throw InvalidSetting("arch", "architecture must be regist3r or dust3r, got '" + arch + "'");
    if (batch < 1) throw InvalidSetting("batch", "batch size " + std::to_string(batch) + " must be >= 1");
    if (random == model.has_value()) throw Error("give exactly one of --random and --model");
  }
};

const tools::FlagSet<ModelBenchSettings>& model_bench_flags() {
  using S = ModelBenchSettings;
  using Flag = tools::FlagSpec<S>;
  static const tools::FlagSet<S> flags(
      "bench model", "",
      "Prints the time, FLOPs and GFLOP/s per stage and per pair, and the peak device memory.",
      {
          Flag{"arch", "regist3r|dust3r", "regist3r", "the network", [](S& s, const std::string& v) { s.arch = v; },
               "arch"},
          Flag{"size", "WxH", "512x384", "image size",
               [](S& s, const std::string& v) {
                 if (std::sscanf(v.c_str(), "%dx%d", &s.width, &s.height) != 2 || s.width <= 0 || s.height <= 0)
                   throw Error("size must be WxH (e.g. 512x384), got '" + v + "'");
               }},
          Flag{"batch", "B", "1", "pairs per forward",
               [](S& s, const std::string& v) { s.batch = tools::parse_int(v); }, "batch"},
          Flag{"model", "MODEL", "", "a checkpoint (.pth, .safetensors or Hugging Face folder); or --random",
               [](S& s, const std::string& v) { s.model = v; }},
          Flag{"random", "", "",
               "the official full-size architecture (ViT-L/16 encoder 24x1024x16 heads, ViT-B decoder 12x768x12 "
               "heads, DPT head 256/128/[96,192,384,768]) with random weights",
               [](S& s, const std::string&) { s.random = true; }},
          tools::device_flag(&S::device),
          Flag{"reps", "N", "1", "forwards timed (the first is cold, the others warm)",
               [](S& s, const std::string& v) { s.reps = std::max(1, tools::parse_int(v)); }},
          Flag{"weights", "auto|f32|f16", "auto: f16 where the device reads float16 texel buffers, as `reconstruct`",
               "device storage of the weight matrices; accumulation is fp32 either way",
               [](S& s, const std::string& v) { s.weights = v; }, "weights"},
          Flag{"profile", "", "", "GPU time per kernel kind and the slowest dispatches of the last run (timestamps)",
               [](S& s, const std::string&) { s.profile = true; }},
      });
  return flags;
}

int model_bench(const std::vector<std::string>& argv) {
  ModelBenchSettings s;
  if (model_bench_flags().parse(argv, s).help) {
    std::printf("%s", model_bench_flags().usage().c_str());
    return 0;
  }
  s.check();
  const std::string& arch = s.arch;
  const int W = s.width, H = s.height;
  const int B = s.batch;
  const int reps = s.reps;

  ContextOptions opt;
  opt.device = s.device;
  Context ctx(opt);
  const auto& info = ctx.info();
  const WeightStorage storage = parse_weight_storage(s.weights, ctx);

  ModelDescription cfg;
  std::unique_ptr<RandomWeights> random;
  std::unique_ptr<LoadedModel> loaded;
  WeightLookup lookup;
  const ModelDescription::Kind kind = arch == "dust3r" ? ModelDescription::Kind::DUSt3R : ModelDescription::Kind::Regist3R;
  if (s.random) {
    cfg = ModelDescription::official(kind);
    random = std::make_unique<RandomWeights>(cfg);
    lookup = random->lookup();
  } else {
    loaded = std::make_unique<LoadedModel>(load_model(*s.model));
    cfg = loaded->config;
    if (cfg.kind != kind) throw Error(*s.model + " is not a " + arch + " checkpoint");
    lookup = loaded->lookup();
  }
  std::printf("device: %s (%s), driver %s %s; %s weight matrices, fp32 activations and accumulation\n",
              info.name.c_str(), info.type_name().c_str(), info.driver_name.c_str(), info.driver_info.c_str(),
              weight_storage_name(storage));
  std::printf("model: %s %s, enc %dx%d/%d heads, dec %dx%d/%d heads, %s head; size %dx%d (WxH), batch %d\n",
              arch.c_str(), s.random ? "(random weights)" : s.model->c_str(), cfg.enc_depth,
              cfg.enc_embed_dim, cfg.enc_num_heads, cfg.dec_depth, cfg.dec_embed_dim, cfg.dec_num_heads,
              cfg.head_type == ModelDescription::HeadType::Dpt ? "DPT" : "linear", W, H, B);
  std::fflush(stdout);

  const StageFlops fl = stage_flops(cfg, H, W);
  std::map<std::string, double> stage_flop;
  auto t0 = std::chrono::steady_clock::now();
  BenchModel model(ctx, cfg, lookup, storage, B, H, W);
  NetworkBase* net = model.net.get();
  if (kind == ModelDescription::Kind::Regist3R) {
    stage_flop = {{"target encoder", fl.target_encoder * B}, {"reference encoder", fl.reference_encoder * B},
                  {"reference decoder", fl.reference_decoder * B}, {"target decoder", fl.target_decoder * B},
                  {"head", fl.head * B}};
  } else {
    stage_flop = {{"target encoder", 2 * fl.target_encoder * B}, {"decoders", 2 * fl.target_decoder * B},
                  {"heads", 2 * fl.head * B}};
  }
  double build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::printf("weights: %.0f MiB on the device (%s) in %zu stage groups (checked in %.0f ms)\n",
              mib(double(net->weight_bytes())), weight_storage_name(storage), net->weights().groups().size(), build_ms);
  std::fflush(stdout);

  net->set_stage_timing(true);
  net->set_profiling(s.profile);
  std::vector<double> totals;
  std::printf("\n%-6s %10s %14s %12s %14s\n", "run", "wall ms", "pipelines ms", "uploads ms", "pipelines made");
  for (int r = 0; r < reps; ++r) {
    net->stage_ms().clear();
    net->profile().clear();
    const double jit0 = ctx.kernels().create_ms_total(), up0 = net->weights().upload_seconds();
    const size_t made0 = ctx.kernels().size();
    auto s = std::chrono::steady_clock::now();
    model.forward();
    totals.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - s).count());
    std::printf("%-6s %10.1f %14.1f %12.1f %14zu\n", r == 0 ? "first" : std::to_string(r + 1).c_str(), totals.back(),
                ctx.kernels().create_ms_total() - jit0, (net->weights().upload_seconds() - up0) * 1e3,
                ctx.kernels().size() - made0);
    std::fflush(stdout);
  }
  std::printf("\n%-20s %12s %12s %10s\n", "stage", "time ms", "GFLOP", "GFLOP/s");
  double compute_ms = 0, flops = 0;
  for (auto& [stage, f] : stage_flop) {
    double ms = net->stage_ms()[stage];
    compute_ms += ms;
    flops += f;
    std::printf("%-20s %12.1f %12.1f %10.1f\n", stage.c_str(), ms, f * 1e-9, ms > 0 ? f / (ms * 1e6) : 0.0);
  }
  std::printf("%-20s %12.1f %12.1f %10.1f\n", "all stages", compute_ms, flops * 1e-9, flops / (compute_ms * 1e6));
  // Cold: the first pair of the process (weight uploads, pipeline creation, the
  // driver's first compile, first touch of memory); warm: the median of the rest.
  std::vector<double> rest(totals.begin() + 1, totals.end());
  std::sort(rest.begin(), rest.end());
  std::printf("\nper pair: first (cold) %.2f s wall; ", totals.front() / 1e3 / B);
  if (rest.empty())
    std::printf("warm: run --reps 2 or more\n");
  else
    std::printf("warm %.2f s wall (median of runs 2..%d), cold/warm %.2fx\n", rest[rest.size() / 2] / 1e3 / B, reps,
                totals.front() / rest[rest.size() / 2]);
  std::printf("stages of the last run %.2f s; %zu weight uploads in all runs, %.1f s\n", compute_ms / 1e3 / B,
              net->weights().upload_count(), net->weights().upload_seconds());
  std::printf("device memory: peak %.0f MiB of a %.0f MiB heap (weights resident now %.0f MiB, activations workspace %.0f MiB)\n",
              mib(double(ctx.peak_allocated_bytes())), mib(double(ctx.heap_budget())),
              mib(double(net->weights().resident_bytes())), mib(double(net->workspace_bytes())));
  std::printf("host memory: peak RSS %.0f MiB (on unified-memory devices it includes the device memory)\n",
              mib(double(peak_rss_bytes())));
  if (s.profile) print_profile(net->profile());
  return 0;
}

}  // namespace

int run_model_bench(const std::vector<std::string>& argv) {
  return model_bench_flags().run([&] { return model_bench(argv); });
}

}  // namespace r3::bench
