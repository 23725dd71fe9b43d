// `regist3r bench SUITE ...`: benchmarks (speed and memory figures live here,
// not in timed unit tests).
#include <cstdio>

#include "tools/bench/bench.h"
#include "tools/command.h"

namespace {

int run_bench(const std::vector<std::string>& argv) {
  if (argv.empty() || argv[0] == "--help" || argv[0] == "-h") {
    std::printf("usage: regist3r bench kernels|model|scale|eval|retrieval|export [options]   (see `regist3r bench SUITE --help`)\n");
    return argv.empty() ? 2 : 0;
  }
  std::vector<std::string> rest(argv.begin() + 1, argv.end());
  if (argv[0] == "kernels") return r3::bench::run_kernel_bench(rest);
  if (argv[0] == "model") return r3::bench::run_model_bench(rest);
  if (argv[0] == "scale") return r3::bench::run_scale_bench(rest);
  if (argv[0] == "eval") return r3::bench::run_eval_bench(rest);
  if (argv[0] == "retrieval") return r3::bench::run_retrieval_bench(rest);
  if (argv[0] == "export") return r3::bench::run_export_bench(rest);
  std::fprintf(stderr, "regist3r bench: unknown suite '%s'\n", argv[0].c_str());
  return 2;
}

}  // namespace

R3_COMMAND("bench", "benchmarks: kernels (per-op GFLOP/s), model (whole forward), scale (reconstruct on growing collections), eval (point-cloud metrics at scale), retrieval (ASMK at scale), export (the output folder of a large reconstruction)", run_bench);
