// `regist3r tune`: measures the kernel configurations of the model's shapes on
// this device and driver and stores the fastest in the tuning table.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <sstream>

#include "model/architecture/model_description.h"
#include "model/random_weights.h"
#include "pipeline/reconstruction.h"
#include "runtime/context.h"
#include "runtime/ops/kernel_tuner.h"
#include "tools/bench/bench_model.h"
#include "tools/command.h"
#include "tools/flag_set.h"

namespace {

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, sep);)
    if (!item.empty()) out.push_back(item);
  return out;
}

// The images per network call of `reconstruct` for WxH: the encoder (the
// stage every image passes through) timed per image at batch 1, 2, 4 and 8
// (kernels tuned for each first, one warm-up pass, then the best of two).
void tune_batch(r3::Context& ctx, r3::NetworkBase& net, r3::TuningTable& table, int W, int H) {
  const std::string cls = r3::batch_shape_class(W, H);
  if (table.find(cls)) return;
  int best = 1;
  double best_ms = 0;
  std::printf("  images per network call at %dx%d (encoder, per image):", W, H);
  for (int b : {1, 2, 4, 8}) {
    std::vector<float> pixels(size_t(b) * 3 * size_t(H) * size_t(W), 0.25f);
    double ms = 0;
    try {
      auto img = net.upload_image(r3::HostTensor::from_floats({b, 3, H, W}, pixels), "images");
      net.encode(img);  // warm-up: tunes the new shapes, grows the workspace
      for (int r = 0; r < 2; ++r) {
        auto t0 = std::chrono::steady_clock::now();
        net.encode(img);
        const double t = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / b;
        ms = r == 0 ? t : std::min(ms, t);
      }
    } catch (const r3::OutOfDeviceMemory&) {
      std::printf(" %d: out of device memory;", b);
      break;
    }
    std::printf(" %d: %.0f ms;", b, ms);
    std::fflush(stdout);
    if (best_ms == 0 || ms < best_ms * 0.97) best = b, best_ms = ms;  // a larger batch must win by 3%
  }
  std::printf(" chosen %d\n", best);
  table.set(cls, r3::TunedEntry{r3::KernelConfig().set("batch", best), best_ms});
}

struct TuneSettings {
  std::string arch = "both";
  std::vector<std::pair<int, int>> sizes = {{512, 384}, {224, 224}};  // W, H
  int batch = 1;
  std::string device, weights = "auto";
  bool retune = false, no_batch = false;

  void check() const {
    if (arch != "regist3r" && arch != "dust3r" && arch != "both")
      throw r3::InvalidSetting("arch", "architecture must be regist3r, dust3r or both, got '" + arch + "'");
    if (batch < 1) throw r3::InvalidSetting("batch", "batch size " + std::to_string(batch) + " must be >= 1");
  }
};

// "512x384,224x224" as (W, H) pairs.
std::vector<std::pair<int, int>> parse_sizes(const std::string& list) {
  std::vector<std::pair<int, int>> sizes;
  for (auto& sz : split(list, ',')) {
    int W = 0, H = 0;
    if (std::sscanf(sz.c_str(), "%dx%d", &W, &H) != 2 || W <= 0 || H <= 0)
      throw r3::Error("sizes must be WxH[,WxH...] (e.g. 512x384), got '" + sz + "'");
    sizes.push_back({W, H});
  }
  return sizes;
}

const r3::tools::FlagSet<TuneSettings>& tune_flags() {
  using Flag = r3::tools::FlagSpec<TuneSettings>;
  static const r3::tools::FlagSet<TuneSettings> flags(
      "tune", "",
      "Runs one forward of the official full-size architectures (random weights) at each size and, for every "
      "GEMM, convolution and attention shape it records, times each candidate configuration and keeps the "
      "fastest in the tuning table of this device and driver version (" + r3::default_tuning_path() +
          "; REGIST3R_TUNING names another file). Later runs of every command use it. Shapes already in the table "
          "are kept unless --retune. With DUSt3R it also times the encoder at 1, 2, 4 and 8 images per call and "
          "keeps the fastest per image as `reconstruct`'s default --batch for that size (--no-batch skips it).",
      {
          Flag{"arch", "regist3r|dust3r|both", "both", "the networks to tune",
               [](TuneSettings& s, const std::string& v) { s.arch = v; }, "arch"},
          Flag{"size", "WxH[,WxH...]", "512x384,224x224", "image sizes",
               [](TuneSettings& s, const std::string& v) { s.sizes = parse_sizes(v); }},
          Flag{"batch", "B", "1", "images per forward",
               [](TuneSettings& s, const std::string& v) { s.batch = r3::tools::parse_int(v); }, "batch"},
          r3::tools::device_flag(&TuneSettings::device),
          Flag{"weights", "auto|f32|f16", "auto", "device storage of the weight matrices",
               [](TuneSettings& s, const std::string& v) { s.weights = v; }, "weights"},
          Flag{"retune", "", "", "measure the shapes already in the table again",
               [](TuneSettings& s, const std::string&) { s.retune = true; }},
          Flag{"no-batch", "", "", "skip timing the images per network call",
               [](TuneSettings& s, const std::string&) { s.no_batch = true; }},
      });
  return flags;
}

int tune_command(const std::vector<std::string>& argv) {
  TuneSettings s;
  if (tune_flags().parse(argv, s).help) {
    std::printf("%s", tune_flags().usage().c_str());
    return 0;
  }
  s.check();
  const std::string& arch = s.arch;
  const auto& sizes = s.sizes;
  const int B = s.batch;
  r3::ContextOptions opt;
  opt.device = s.device;
  opt.tune_on_first_use = true;
  r3::Context ctx(opt);
  auto& table = ctx.tuning();
  if (table.path().empty())
    throw r3::Error("no tuning table to write: set REGIST3R_TUNING=FILE (or HOME / XDG_CACHE_HOME)");
  if (s.retune) {
    auto entries = table.entries();
    for (auto& [cls, e] : entries) table.erase(cls);
  }
  const auto storage = r3::parse_weight_storage(s.weights, ctx);
  std::printf("tuning %s (driver %s %s), %s weights, into %s (%zu shape classes there)\n", ctx.info().name.c_str(),
              ctx.info().driver_name.c_str(), ctx.info().driver_info.c_str(), r3::weight_storage_name(storage),
              table.path().c_str(), table.entries().size());
  std::fflush(stdout);
  int measured = 0;
  r3::ops::set_tune_observer([&](const std::string& cls, const std::vector<r3::ops::CandidateTiming>& timings,
                                 const r3::KernelConfig& chosen) {
    ++measured;
    double chosen_ms = 0;
    for (auto& t : timings)
      if (t.config == chosen) chosen_ms = t.ms;
    const double default_ms = timings.front().ms;  // the built-in default is the first candidate
    std::printf("  %-70s %-30s %8.2f ms", cls.c_str(), chosen.str().c_str(), chosen_ms);
    if (default_ms > 0) std::printf(" (default %.2f ms, %.2fx)", default_ms, default_ms / chosen_ms);
    std::printf("\n");
    std::fflush(stdout);
  });
  std::vector<r3::ModelDescription::Kind> kinds;
  if (arch != "dust3r") kinds.push_back(r3::ModelDescription::Kind::Regist3R);
  if (arch != "regist3r") kinds.push_back(r3::ModelDescription::Kind::DUSt3R);
  for (auto kind : kinds) {
    const auto cfg = r3::ModelDescription::official(kind);
    r3::RandomWeights random(cfg);
    for (auto [W, H] : sizes) {
      std::printf("%s at %dx%d, batch %d:\n", kind == r3::ModelDescription::Kind::Regist3R ? "Regist3R" : "DUSt3R", W, H, B);
      std::fflush(stdout);
      r3::bench::BenchModel model(ctx, cfg, random.lookup(), storage, B, H, W);
      model.forward();
      if (kind == r3::ModelDescription::Kind::DUSt3R && !s.no_batch) tune_batch(ctx, *model.net, table, W, H);
      ctx.tuning().save();  // keep what was measured, even if a later size fails
    }
  }
  ctx.tuning().save();
  std::printf("measured %d shape classes; %zu in the table %s\n", measured, table.entries().size(), table.path().c_str());
  return 0;
}

int run_tune(const std::vector<std::string>& argv) {
  return tune_flags().run([&] { return tune_command(argv); });
}

}  // namespace

R3_COMMAND("tune", "measure kernel configurations on this device and driver; store the fastest", run_tune);
