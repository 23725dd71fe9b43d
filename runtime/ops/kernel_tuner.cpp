#include "runtime/ops/kernel_tuner.h"

#include <algorithm>
#include <chrono>
#include <limits>

#include "core/error.h"

namespace r3::ops {
namespace {

TuneObserver& observer() {
  static TuneObserver o;
  return o;
}

}  // namespace

void set_tune_observer(TuneObserver o) { observer() = std::move(o); }

DeviceTensor tuning_scratch(Context& ctx, std::vector<int64_t> shape, const std::string& label) {
  auto t = DeviceTensor::create(ctx, std::move(shape), DType::F32, label);
  t.upload(std::vector<float>(size_t(t.numel()), 0.25f));
  return t;
}

std::vector<CandidateTiming> time_candidates(Context& ctx, const std::vector<KernelConfig>& candidates,
                                             const ConfigRecorder& record, int reps) {
  std::vector<CandidateTiming> out;
  bool any = false;
  for (const auto& c : candidates) {
    CandidateTiming t;
    t.config = c;
    try {
      CommandStream cs(ctx, /*profile=*/ctx.info().timestamps);
      record(cs, c);  // warm-up: creates and compiles the pipeline
      cs.submit_and_wait();
      double best = std::numeric_limits<double>::infinity();
      for (int r = 0; r < std::max(1, reps); ++r) {
        record(cs, c);
        cs.submit_and_wait();
        best = std::min(best, cs.last_submit_gpu_ms());
      }
      t.ms = best;
      any = true;
    } catch (const OutOfDeviceMemory&) {
      throw;
    } catch (const std::exception& e) {
      t.error = e.what();
    }
    out.push_back(std::move(t));
  }
  if (!any) {
    std::string why;
    for (auto& t : out) why += (why.empty() ? "" : "; ") + t.config.str() + ": " + t.error;
    throw Error("kernel tuning: no candidate ran (" + why + ")");
  }
  return out;
}

std::optional<KernelConfig> tuned_config(Context& ctx, const std::string& shape_class,
                                         const std::vector<KernelConfig>& candidates,
                                         const std::function<ConfigRecorder()>& setup) {
  TuningTable& table = ctx.tuning();
  if (const TunedEntry* e = table.find(shape_class)) return e->config;
  if (table.mode != TuneMode::OnFirstUse || candidates.empty()) return std::nullopt;
  std::vector<CandidateTiming> timings;
  try {
    auto record = setup();
    timings = time_candidates(ctx, candidates, record);
  } catch (const OutOfDeviceMemory&) {
    return std::nullopt;  // no room for scratch next to the model: keep the default
  }
  const CandidateTiming* best = nullptr;
  for (auto& t : timings)
    if (t.ms >= 0 && (!best || t.ms < best->ms)) best = &t;
  table.set(shape_class, TunedEntry{best->config, best->ms});
  if (observer()) observer()(shape_class, timings, best->config);
  return best->config;
}

}  // namespace r3::ops
