#pragma once
// Op-level benchmark cases for `regist3r bench kernels`: each case allocates its
// tensors on the context and returns a function that records its dispatches.
#include <functional>
#include <string>
#include <vector>

#include "runtime/command_stream.h"
#include "runtime/context.h"

namespace r3::bench {

struct KernelBenchCase {
  std::string name;   // op name, e.g. "linear"
  std::string variant = "auto";  // kernel variant (issue #6), e.g. "smem" for linear
  std::string shape;  // e.g. "768x1024x4096"
  double flops = 0;   // per run; 0 for memory-bound ops
  double bytes = 0;   // bytes moved per run (for GB/s)
  // Allocates inputs/outputs and returns the recorder (called once per repetition).
  std::function<std::function<void(CommandStream&)>(Context&)> setup;
  // Why the variant cannot run on the device ("" or unset: it can); printed as "not run (...)".
  std::function<std::string(const DeviceInfo&)> unavailable;
};

// Kernel variant names accepted by --variant, per op family.
std::vector<std::string> linear_variant_names();      // auto, cpu-tiled, smem, coopmat
std::vector<std::string> layer_norm_variant_names();  // auto, per-row, subgroup

// The cases; ops with variants get one case per name in `variants` that they
// know ("all": every variant), or their auto variant if none matches.
std::vector<KernelBenchCase> kernel_bench_cases(const std::vector<std::string>& variants = {"auto"});

}  // namespace r3::bench
