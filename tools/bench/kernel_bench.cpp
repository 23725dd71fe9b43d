#include <algorithm>
#include <cstdio>
#include <regex>

#include "runtime/ops/kernel_tuner.h"
#include "tools/bench/bench.h"
#include "tools/bench/kernel_bench.h"
#include "tools/flag_set.h"

namespace r3::bench {

namespace {

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

struct KernelBenchSettings {
  std::string filter = ".*";
  std::string device;
  int reps = 5;
  std::vector<std::string> variants;  // "auto", "all" or variant names
  bool sweep = false;
};

const tools::FlagSet<KernelBenchSettings>& kernel_bench_flags() {
  using S = KernelBenchSettings;
  using Flag = tools::FlagSpec<S>;
  static const tools::FlagSet<S> flags(
      "bench kernels", "",
      "Times each kernel at the real model's shapes (GPU timestamps, median of N runs) and prints GFLOP/s "
      "(compute-bound ops) or GB/s (memory-bound ops). The config column is the kernel configuration used: the "
      "tuning table's entry for this device, driver and shape (`regist3r tune`), else the built-in default.\n"
      "Variants: linear: " + join(linear_variant_names()) + "; layer_norm: " + join(layer_norm_variant_names()) + ".",
      {
          Flag{"filter", "REGEX", ".*", "only the cases whose name matches",
               [](S& s, const std::string& v) {
                 try {
                   std::regex check(v);
                 } catch (const std::regex_error&) {
                   throw Error("'" + v + "' is not a regular expression");
                 }
                 s.filter = v;
               }},
          tools::device_flag(&S::device),
          Flag{"reps", "N", "5", "timed runs per case (the median is printed)",
               [](S& s, const std::string& v) { s.reps = std::max(1, tools::parse_int(v)); }},
          Flag{"variant", "LIST", "auto",
               "comma-separated kernel variants to time, or 'all'; auto: the one the model uses on this device. "
               "Variants the device cannot run are listed as not run",
               [](S& s, const std::string& list) {
                 s.variants.clear();
                 size_t start = 0;
                 while (start <= list.size()) {
                   size_t end = list.find(',', start);
                   if (end == std::string::npos) end = list.size();
                   std::string name = list.substr(start, end - start);
                   auto known = [&](const std::vector<std::string>& names) {
                     return std::find(names.begin(), names.end(), name) != names.end();
                   };
                   if (name != "auto" && name != "all" && !known(linear_variant_names()) &&
                       !known(layer_norm_variant_names()))
                     throw Error("unknown variant '" + name + "' (all; linear: " + join(linear_variant_names()) +
                                 "; layer_norm: " + join(layer_norm_variant_names()) + ")");
                   s.variants.push_back(name);
                   start = end + 1;
                 }
               }},
          Flag{"sweep", "", "",
               "time every candidate configuration of the tunable kernels (linear, conv2d, attention) for each case "
               "and mark the fastest (the choice `regist3r tune` would store); nothing is saved",
               [](S& s, const std::string&) { s.sweep = true; }},
      });
  return flags;
}

int kernel_bench(const std::vector<std::string>& argv) {
  KernelBenchSettings settings;
  if (kernel_bench_flags().parse(argv, settings).help) {
    std::printf("%s", kernel_bench_flags().usage().c_str());
    return 0;
  }
  const std::vector<std::string> variants =
      settings.variants.empty() ? std::vector<std::string>{"auto"} : settings.variants;
  std::regex filter(settings.filter);
  const int reps = settings.reps;
  ContextOptions opt;
  opt.device = settings.device;
  const bool sweep = settings.sweep;
  if (sweep) opt.tuning_path = "off";  // an empty in-memory table: every case is measured
  Context ctx(opt);
  const auto& info = ctx.info();
  double case_flops = 0;
  if (sweep) {
    ctx.tuning().mode = TuneMode::OnFirstUse;
    ops::set_tune_observer([&](const std::string& cls, const std::vector<ops::CandidateTiming>& timings,
                               const KernelConfig& chosen) {
      std::printf("  sweep %s\n", cls.c_str());
      for (auto& t : timings) {
        if (t.ms < 0) {
          std::printf("    %-34s failed: %s\n", t.config.str().c_str(), t.error.c_str());
          continue;
        }
        char gf[32] = "";
        if (case_flops > 0) std::snprintf(gf, sizeof gf, "%8.1f GFLOP/s", case_flops / (t.ms * 1e6));
        std::printf("  %s %-34s %9.2f ms %s\n", t.config == chosen ? "*" : " ", t.config.str().c_str(), t.ms, gf);
      }
      std::fflush(stdout);
    });
  }
  std::printf("device: %s (%s), driver %s %s, Vulkan %s; fp32 activations and weights (f16 where marked), fp32 accumulation; median of %d runs\n",
              info.name.c_str(), info.type_name().c_str(), info.driver_name.c_str(), info.driver_info.c_str(),
              info.api_version_str().c_str(), reps);
  if (!info.timestamps) std::printf("note: no timestamp support; times are submit-to-fence wall times\n");
  std::printf("%-20s %-10s %-18s %10s %10s %10s  %s\n", "kernel", "variant", "shape", "median ms", "GFLOP/s", "GB/s",
              "config");
  int run = 0;
  for (auto& c : kernel_bench_cases(variants)) {
    if (!std::regex_search(c.name + " " + c.variant + " " + c.shape, filter)) continue;
    ++run;
    if (std::string why = c.unavailable ? c.unavailable(info) : ""; !why.empty()) {
      std::printf("%-14s %-10s %-18s not run (%s)\n", c.name.c_str(), c.variant.c_str(), c.shape.c_str(), why.c_str());
      std::fflush(stdout);
      continue;
    }
    case_flops = c.flops;
    auto record = c.setup(ctx);
    CommandStream cs(ctx, /*profile=*/true);
    record(cs);  // warm-up (also creates the pipeline)
    cs.submit_and_wait();
    std::vector<double> ms;
    for (int r = 0; r < reps; ++r) {
      record(cs);
      cs.submit_and_wait();
      ms.push_back(cs.last_submit_gpu_ms());
    }
    std::sort(ms.begin(), ms.end());
    double med = ms[ms.size() / 2];
    char gf[32] = "-", gb[32] = "-";
    if (c.flops > 0) std::snprintf(gf, sizeof gf, "%.1f", c.flops / (med * 1e6));
    if (c.bytes > 0) std::snprintf(gb, sizeof gb, "%.1f", c.bytes / (med * 1e6));
    // The configuration, as the op labels its dispatch ("... [tm=24 tn=16 il=1]").
    std::string config;
    if (cs.profiling() && !cs.timings().empty()) {
      const std::string& label = cs.timings().back().label;
      if (auto open = label.rfind('['); open != std::string::npos && label.back() == ']')
        config = label.substr(open + 1, label.size() - open - 2);
      if (config.find('=') == std::string::npos) config.clear();  // a shape in brackets, not "k=v" settings
    }
    std::printf("%-20s %-10s %-18s %10.2f %10s %10s  %s\n", c.name.c_str(), c.variant.c_str(), c.shape.c_str(), med,
                gf, gb, config.c_str());
    std::fflush(stdout);
  }
  if (!run) {
    std::fprintf(stderr, "regist3r bench kernels: no case matches --filter\n");
    return 1;
  }
  return 0;
}

}  // namespace

int run_kernel_bench(const std::vector<std::string>& argv) {
  return kernel_bench_flags().run([&] { return kernel_bench(argv); });
}

}  // namespace r3::bench
