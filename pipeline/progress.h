#pragma once
// Progress on stderr per stage and the stage timing table.
//
// Two styles, picked from whether the stream is a terminal:
//  - terminal: one line per stage, redrawn in place with '\r' (bar, count,
//    rate, ETA; at most every 0.1 s) and ended with a newline when the stage ends;
//  - plain (logs, CI): "[stage] ..." lines, a count line only when at least 1 s
//    and 5% of the stage have passed since the last one, and always the stage's
//    "started" and final lines.
// Quiet prints neither; notes (warnings) are printed in every mode.
#include <chrono>
#include <cstdio>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

namespace r3 {

enum class ProgressStyle { Auto, Terminal, Plain };

struct ProgressOptions {
  bool quiet = false;
  ProgressStyle style = ProgressStyle::Auto;  // Auto: Terminal when `stream` is a terminal
  std::FILE* stream = stderr;
  int width = 0;                              // terminal columns; 0: asked from the terminal, else 80
  std::function<double()> clock;              // seconds; unset: the steady clock (tests pass their own)
  // How the front end spells a setting a note points at (a command-line flag);
  // unset: "setting NAME".
  std::function<std::string(const std::string& setting)> setting_name;
};

class Progress {
 public:
  explicit Progress(bool quiet) : Progress(ProgressOptions{quiet}) {}
  explicit Progress(ProgressOptions options);

  // Starts a stage of `total` items named `unit` (0: a single step).
  void begin(const std::string& stage, size_t total = 0, const std::string& unit = "image");
  void advance(size_t n = 1);  // thread-safe
  void end();
  // A warning or remark, printed even when quiet. With `setting`, the message
  // is followed by how the front end spells it: "... (--focal)".
  void note(const std::string& message, const std::string& setting = "");
  bool terminal() const { return terminal_; }

  struct StageTime {
    std::string stage;
    double seconds = 0;
  };
  const std::vector<StageTime>& times() const { return times_; }
  void add_time(const std::string& stage, double seconds);
  double seconds(const std::string& stage) const;

 private:
  double now() const;
  std::string count_text(double elapsed) const;  // "5/8 images, 2.31 images/s, ETA 1.3 s"
  std::string bar_line(double elapsed) const;     // the terminal line of the current stage
  void draw(const std::string& line);             // terminal: replaces the current line
  void clear_line();
  void add_time_locked(const std::string& stage, double seconds);

  ProgressOptions options_;
  bool terminal_ = false;
  int width_ = 80;
  std::mutex mutex_;
  std::string stage_, unit_;
  size_t total_ = 0, done_ = 0;
  bool in_stage_ = false;
  double start_ = 0;
  double last_print_ = 0;       // when the last line was printed (plain) or drawn (terminal)
  size_t last_print_done_ = 0;  // done_ at that line (plain)
  size_t drawn_length_ = 0;     // characters of the line on the terminal now
  std::chrono::steady_clock::time_point epoch_ = std::chrono::steady_clock::now();
  std::vector<StageTime> times_;
};

// A duration as a person reads it: "4.2 s", "1:23", "2:03:07".
std::string duration_text(double seconds);

}  // namespace r3
