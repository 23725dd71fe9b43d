// `regist3r tune`: measures the kernel configurations of the model's shapes on
// this device and driver and stores the fastest in the tuning table.
#include <cstdio>
#include <memory>
#include <sstream>

#include "model/network_config.h"
#include "model/random_weights.h"
#include "runtime/context.h"
#include "runtime/ops/kernel_tuner.h"
#include "tools/args.h"
#include "tools/bench/bench_model.h"
#include "tools/command.h"

namespace {

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, sep);)
    if (!item.empty()) out.push_back(item);
  return out;
}

int run_tune(const std::vector<std::string>& argv) {
  r3::tools::Args args(argv, {"help", "retune"}, {"arch", "size", "batch", "device", "weights"});
  if (args.flag("help")) {
    std::printf(
        "usage: regist3r tune [--arch regist3r|dust3r|both] [--size WxH[,WxH...]] [--batch B] [--device D]\n"
        "                     [--weights auto|f32|f16] [--retune]\n"
        "  Runs one forward of the official full-size architectures (random weights) at each size and, for\n"
        "  every GEMM, convolution and attention shape it records, times each candidate configuration and\n"
        "  keeps the fastest in the tuning table of this device and driver version (%s; REGIST3R_TUNING\n"
        "  names another file). Later runs of every command use it. Shapes already in the table are kept\n"
        "  unless --retune. Defaults: --arch both, --size 512x384,224x224, --batch 1.\n",
        r3::default_tuning_path().c_str());
    return 0;
  }
  const std::string arch = args.get_or("arch", "both");
  if (arch != "regist3r" && arch != "dust3r" && arch != "both")
    throw r3::Error("--arch must be regist3r, dust3r or both, got '" + arch + "'");
  std::vector<std::pair<int, int>> sizes;
  for (auto& sz : split(args.get_or("size", "512x384,224x224"), ',')) {
    int W = 0, H = 0;
    if (std::sscanf(sz.c_str(), "%dx%d", &W, &H) != 2 || W <= 0 || H <= 0)
      throw r3::Error("--size must be WxH[,WxH...] (e.g. 512x384), got '" + sz + "'");
    sizes.push_back({W, H});
  }
  const int B = args.get_int("batch", 1);
  if (B < 1) throw r3::Error("--batch must be >= 1");

  r3::ContextOptions opt;
  opt.device = args.get_or("device", "");
  opt.tune_on_first_use = true;
  r3::Context ctx(opt);
  auto& table = ctx.tuning();
  if (table.path().empty())
    throw r3::Error("no tuning table to write: set REGIST3R_TUNING=FILE (or HOME / XDG_CACHE_HOME)");
  if (args.flag("retune")) {
    auto entries = table.entries();
    for (auto& [cls, e] : entries) table.erase(cls);
  }
  const auto storage = r3::parse_weight_storage(args.get_or("weights", "auto"), ctx);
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
  std::vector<r3::NetworkKind> kinds;
  if (arch != "dust3r") kinds.push_back(r3::NetworkKind::Regist3R);
  if (arch != "regist3r") kinds.push_back(r3::NetworkKind::DUSt3R);
  for (auto kind : kinds) {
    const auto cfg = r3::NetworkConfig::official(kind);
    r3::RandomWeights random(cfg);
    for (auto [W, H] : sizes) {
      std::printf("%s at %dx%d, batch %d:\n", kind == r3::NetworkKind::Regist3R ? "Regist3R" : "DUSt3R", W, H, B);
      std::fflush(stdout);
      r3::bench::BenchModel model(ctx, cfg, random.lookup(), storage, B, H, W);
      model.forward();
      ctx.save_tuning();  // keep what was measured, even if a later size fails
    }
  }
  ctx.save_tuning();
  std::printf("measured %d shape classes; %zu in the table %s\n", measured, table.entries().size(), table.path().c_str());
  return 0;
}

}  // namespace

R3_COMMAND("tune", "measure kernel configurations on this device and driver; store the fastest", run_tune);
