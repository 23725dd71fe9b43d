#include "pipeline/progress.h"

#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace r3 {
namespace {

constexpr double kPlainInterval = 1.0;      // seconds between plain count lines, at least
constexpr double kPlainFraction = 0.05;     // and this much more of the stage done
constexpr double kTerminalInterval = 0.1;   // redraws of the terminal line, at most every
constexpr int kTailRoom = 40;               // terminal columns kept for count, rate and ETA

std::string format(const char* fmt, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, fmt, v);
  return buf;
}

std::string plural(const std::string& unit, size_t n) { return n == 1 ? unit : unit + "s"; }

// "2.31 images/s", or "3.4 s/image" below one item per second.
std::string rate_text(size_t done, double elapsed, const std::string& unit) {
  if (done == 0 || elapsed <= 0) return "";
  const double rate = double(done) / elapsed;
  if (rate >= 1) return format("%.2f ", rate) + unit + "s/s";
  return format("%.1f s/", 1 / rate) + unit;
}

}  // namespace

std::string duration_text(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  if (seconds < 60) return format("%.1f s", seconds);
  const long s = std::lround(seconds);
  char buf[32];
  if (s < 3600)
    std::snprintf(buf, sizeof buf, "%ld:%02ld", s / 60, s % 60);
  else
    std::snprintf(buf, sizeof buf, "%ld:%02ld:%02ld", s / 3600, s / 60 % 60, s % 60);
  return buf;
}

Progress::Progress(ProgressOptions options) : options_(std::move(options)) {
  if (!options_.stream) options_.stream = stderr;
  const int fd = ::fileno(options_.stream);
  terminal_ = options_.style == ProgressStyle::Terminal ||
              (options_.style == ProgressStyle::Auto && fd >= 0 && ::isatty(fd));
  width_ = options_.width;
  if (width_ <= 0) {
    winsize ws{};
    width_ = fd >= 0 && ::ioctl(fd, TIOCGWINSZ, &ws) == 0 && ws.ws_col > 0 ? int(ws.ws_col) : 80;
  }
}

double Progress::now() const {
  if (options_.clock) return options_.clock();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - epoch_).count();
}

std::string Progress::count_text(double elapsed) const {
  std::string s = std::to_string(done_) + "/" + std::to_string(total_) + " " + plural(unit_, total_);
  const std::string rate = rate_text(done_, elapsed, unit_);
  if (!rate.empty()) s += ", " + rate;
  if (done_ > 0 && done_ < total_) s += ", ETA " + duration_text(elapsed / double(done_) * double(total_ - done_));
  return s;
}

std::string Progress::bar_line(double elapsed) const {
  const std::string head = "[" + stage_ + "] ";
  if (!total_) return head + duration_text(elapsed);
  const size_t done = std::min(done_, total_);
  const int percent = int(100 * done / total_);
  // Built by appending: GCC 12 warns (-Wrestrict, a false positive) on "literal" + std::string here.
  std::string tail = " ";
  tail += std::to_string(done);
  tail += '/';
  tail += std::to_string(total_);
  const std::string rate = rate_text(done, elapsed, unit_);
  if (!rate.empty()) tail += "  " + rate;
  if (done < total_)
    tail += "  ETA " + (done ? duration_text(elapsed / double(done) * double(total_ - done)) : std::string("?"));
  else
    tail += "  " + duration_text(elapsed);
  const std::string pct = format("%3.0f%% ", percent);
  // The bar gets a fixed width for the stage (the rest stays in place as the
  // numbers change): what is left of the terminal after the other fields,
  // kTailRoom for the numbers and one column spare (writing the last column
  // makes some terminals wrap), at most 40; none below 10.
  const int bar = std::min(40, width_ - 1 - int(head.size() + pct.size()) - 2 - kTailRoom);
  std::string line = head + pct;
  if (bar >= 10) {
    const int filled = int(double(bar) * double(done) / double(total_));
    line += '[';
    line.append(size_t(filled), '#');
    line.append(size_t(bar - filled), '.');
    line += ']';
  }
  line += tail;
  if (int(line.size()) > width_ - 1) line.resize(size_t(std::max(width_ - 1, 1)));
  return line;
}

void Progress::draw(const std::string& line) {
  std::string out = "\r" + line;
  if (line.size() < drawn_length_) out += std::string(drawn_length_ - line.size(), ' ');
  std::fputs(out.c_str(), options_.stream);
  std::fflush(options_.stream);
  drawn_length_ = line.size();
}

void Progress::clear_line() {
  if (!drawn_length_) return;
  std::fprintf(options_.stream, "\r%s\r", std::string(drawn_length_, ' ').c_str());
  drawn_length_ = 0;
}

void Progress::begin(const std::string& stage, size_t total, const std::string& unit) {
  std::lock_guard<std::mutex> lock(mutex_);
  stage_ = stage;
  unit_ = unit;
  total_ = total;
  done_ = 0;
  in_stage_ = true;
  start_ = last_print_ = now();
  last_print_done_ = 0;
  if (options_.quiet) return;
  if (terminal_) {
    draw(bar_line(0));
  } else {
    std::fprintf(options_.stream, "[%s] started%s\n", stage.c_str(),
                 total ? (" (" + std::to_string(total) + " " + plural(unit, total) + ")").c_str() : "");
    std::fflush(options_.stream);
  }
}

void Progress::advance(size_t n) {
  std::lock_guard<std::mutex> lock(mutex_);
  done_ += n;
  if (options_.quiet || !total_ || done_ >= total_) return;  // the final line comes from end()
  const double t = now();
  if (terminal_) {
    if (t - last_print_ < kTerminalInterval) return;
    last_print_ = t;
    draw(bar_line(t - start_));
    return;
  }
  if (t - last_print_ < kPlainInterval || double(done_ - last_print_done_) < kPlainFraction * double(total_)) return;
  last_print_ = t;
  last_print_done_ = done_;
  std::fprintf(options_.stream, "[%s] %s\n", stage_.c_str(), count_text(t - start_).c_str());
  std::fflush(options_.stream);
}

void Progress::end() {
  std::lock_guard<std::mutex> lock(mutex_);
  const double el = now() - start_;
  in_stage_ = false;
  add_time_locked(stage_, el);
  if (options_.quiet) return;
  if (terminal_) {
    draw(total_ ? bar_line(el) : "[" + stage_ + "] done in " + format("%.2f s", el));
    std::fputc('\n', options_.stream);
    drawn_length_ = 0;
  } else if (total_) {
    std::fprintf(options_.stream, "[%s] done: %zu %s in %s%s\n", stage_.c_str(), done_, plural(unit_, done_).c_str(),
                 duration_text(el).c_str(),
                 rate_text(done_, el, unit_).empty() ? "" : (" (" + rate_text(done_, el, unit_) + ")").c_str());
  } else {
    std::fprintf(options_.stream, "[%s] done in %.2f s\n", stage_.c_str(), el);
  }
  std::fflush(options_.stream);
}

void Progress::note(const std::string& message, const std::string& setting) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::string text = message;
  if (!setting.empty())
    text += " (" + (options_.setting_name ? options_.setting_name(setting) : "setting " + setting) + ")";
  const bool redraw = terminal_ && !options_.quiet && in_stage_;
  if (terminal_) clear_line();
  std::fprintf(options_.stream, "warning: %s\n", text.c_str());
  if (redraw) draw(bar_line(now() - start_));
  std::fflush(options_.stream);
}

void Progress::add_time(const std::string& stage, double seconds) {
  std::lock_guard<std::mutex> lock(mutex_);
  add_time_locked(stage, seconds);
}

void Progress::add_time_locked(const std::string& stage, double seconds) {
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
