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
  std::string shape;  // e.g. "768x1024x4096"
  double flops = 0;   // per run; 0 for memory-bound ops
  double bytes = 0;   // bytes moved per run (for GB/s)
  // Allocates inputs/outputs and returns the recorder (called once per repetition).
  std::function<std::function<void(CommandStream&)>(Context&)> setup;
};

std::vector<KernelBenchCase> kernel_bench_cases();

}  // namespace r3::bench
