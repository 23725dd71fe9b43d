#pragma once
// Progress on stderr per stage (counts and ETA) and the stage timing table.
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

namespace r3 {

class Progress {
 public:
  explicit Progress(bool quiet) : quiet_(quiet) {}
  // Starts a stage of `total` items (0: a single step).
  void begin(const std::string& stage, size_t total = 0);
  void advance(size_t n = 1);
  void end();
  void note(const std::string& message);  // a warning or remark, printed even when quiet
  struct StageTime {
    std::string stage;
    double seconds = 0;
  };
  const std::vector<StageTime>& times() const { return times_; }
  void add_time(const std::string& stage, double seconds);
  double seconds(const std::string& stage) const;

 private:
  bool quiet_;
  std::string stage_;
  size_t total_ = 0, done_ = 0;
  std::chrono::steady_clock::time_point start_;
  std::vector<StageTime> times_;
};

}  // namespace r3
