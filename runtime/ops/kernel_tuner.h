#pragma once
// Measures kernel configurations (runtime/tuning.h) and picks the fastest.
// The ops call tuned_config() where they choose their tiles: it answers from
// the context's table, or, in TuneMode::OnFirstUse for a shape class without
// an entry, times every candidate on scratch tensors of the real shape (in a
// stream of its own, submitted at once) and stores the winner.
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "runtime/command_stream.h"
#include "runtime/context.h"
#include "runtime/tuning.h"

namespace r3::ops {

// Records one run of the op with a configuration.
using ConfigRecorder = std::function<void(CommandStream&, const KernelConfig&)>;

struct CandidateTiming {
  KernelConfig config;
  double ms = -1;     // best of the timed runs; -1 when it failed
  std::string error;  // why it failed (it is then never chosen)
};

// Times each candidate: one warm-up run (pipeline creation and the driver's
// compile), then the best of `reps` runs by GPU timestamps (wall time where the
// device has none). Throws r3::Error when every candidate failed.
std::vector<CandidateTiming> time_candidates(Context& ctx, const std::vector<KernelConfig>& candidates,
                                             const ConfigRecorder& record, int reps = 2);

// Called with every shape class measured on first use (the sweep of `bench kernels`).
using TuneObserver = std::function<void(const std::string& shape_class, const std::vector<CandidateTiming>&,
                                        const KernelConfig& chosen)>;
void set_tune_observer(TuneObserver observer);

// The configuration for `shape_class`: the table's entry, or in OnFirstUse
// mode the fastest of `candidates` measured now with the recorder `setup()`
// returns (its scratch tensors live as long as the recorder). nullopt: no
// entry and nothing measured (the op uses its default). A shape class whose
// scratch does not fit the device is not measured.
std::optional<KernelConfig> tuned_config(Context& ctx, const std::string& shape_class,
                                         const std::vector<KernelConfig>& candidates,
                                         const std::function<ConfigRecorder()>& setup);

// A float32 scratch tensor filled with a small constant (no denormals or NaNs
// that would change a CPU device's timing).
DeviceTensor tuning_scratch(Context& ctx, std::vector<int64_t> shape, const std::string& label);

}  // namespace r3::ops
