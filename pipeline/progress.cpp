#include "pipeline/progress.h"

namespace r3 {

void Progress::begin(const std::string& stage, size_t total) {
  stage_ = stage;
  total_ = total;
  done_ = 0;
  start_ = std::chrono::steady_clock::now();
  if (!quiet_) std::fprintf(stderr, "[%s] started%s\n", stage.c_str(), total ? (" (" + std::to_string(total) + ")").c_str() : "");
}

void Progress::advance(size_t n) {
  done_ += n;
  if (quiet_ || !total_) return;
  double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  double eta = done_ ? el / double(done_) * double(total_ - std::min(done_, total_)) : 0;
  std::fprintf(stderr, "[%s] %zu/%zu  %.1f s elapsed, ETA %.1f s\n", stage_.c_str(), done_, total_, el, eta);
}

void Progress::end() {
  double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  add_time(stage_, el);
  if (!quiet_) std::fprintf(stderr, "[%s] done in %.2f s\n", stage_.c_str(), el);
}

void Progress::note(const std::string& message) { std::fprintf(stderr, "warning: %s\n", message.c_str()); }

void Progress::add_time(const std::string& stage, double seconds) {
  for (auto& t : times_)
    if (t.stage == stage) {
      t.seconds += seconds;
      return;
    }
  times_.push_back({stage, seconds});
}

double Progress::seconds(const std::string& stage) const {
  for (auto& t : times_)
    if (t.stage == stage) return t.seconds;
  return 0;
}

}  // namespace r3
