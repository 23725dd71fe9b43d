// `regist3r bench scale`: the whole `reconstruct` on growing image collections
// (crops of a few real images), one fresh process per size, with the seconds
// of every stage and the peak host RSS of that process (wait4's ru_maxrss):
// what host memory and time do as the collection grows.
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/invalid_setting.h"
#include "tools/bench/bench.h"
#include "tools/flag_set.h"

namespace r3::bench {
namespace {
namespace fs = std::filesystem;

struct ScaleBenchSettings {
  std::vector<std::string> source;  // images (files or folders) the crops are cut from
  std::vector<int> counts{250, 1000, 2000};
  std::string dust3r, regist3r;
  std::string work = "bench_scale";
  int size = 224;
  std::vector<std::string> extra;  // further reconstruct arguments
  bool keep = false;
};

std::vector<int> parse_counts(const std::string& v) {
  std::vector<int> out;
  std::stringstream ss(v);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const int n = tools::parse_int(item);
    if (n < 2) throw Error("image count " + item + " must be >= 2");
    out.push_back(n);
  }
  if (out.empty()) throw Error("no image counts in '" + v + "'");
  return out;
}

const tools::FlagSet<ScaleBenchSettings>& scale_bench_flags() {
  using S = ScaleBenchSettings;
  using Flag = tools::FlagSpec<S>;
  static const tools::FlagSet<S> flags(
      "bench scale", "",
      "Cuts N crops (random windows of 60-95% of a source image, resized to 512x384, JPEG) from the source images for "
      "each N, runs `regist3r reconstruct` on them in a fresh process, and prints per N the seconds of every stage "
      "and the peak host RSS.",
      {
          Flag{"source", "FILE|DIR", "", "images to cut the crops from",
               [](S& s, const std::string& v) { s.source.push_back(v); }, "", true, true, true},
          Flag{"counts", "N,N,...", "250,1000,2000", "collection sizes",
               [](S& s, const std::string& v) { s.counts = parse_counts(v); }},
          Flag{"dust3r", "MODEL", "", "DUSt3R checkpoint", [](S& s, const std::string& v) { s.dust3r = v; }, "", true},
          Flag{"regist3r", "MODEL", "", "Regist3R checkpoint", [](S& s, const std::string& v) { s.regist3r = v; }, "",
               true},
          Flag{"size", "224|512", "224", "reconstruct --size", [](S& s, const std::string& v) { s.size = tools::parse_int(v); }},
          Flag{"work", "DIR", "bench_scale", "folder for the crops and the runs' outputs",
               [](S& s, const std::string& v) { s.work = v; }},
          Flag{"arg", "ARG", "", "a further argument for reconstruct (repeatable, e.g. --arg=--focal --arg=200)",
               [](S& s, const std::string& v) { s.extra.push_back(v); }, "", false, true},
          Flag{"keep", "", "", "keep the crops and outputs", [](S& s, const std::string&) { s.keep = true; }},
      });
  return flags;
}

std::vector<std::string> source_images(const std::vector<std::string>& sources) {
  std::vector<std::string> out;
  for (const auto& s : sources) {
    if (fs::is_directory(s)) {
      std::vector<std::string> in_dir;
      for (const auto& e : fs::directory_iterator(s)) {
        auto ext = e.path().extension().string();
        std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
        if (ext == ".jpg" || ext == ".jpeg" || ext == ".png") in_dir.push_back(e.path().string());
      }
      std::sort(in_dir.begin(), in_dir.end());
      out.insert(out.end(), in_dir.begin(), in_dir.end());
    } else {
      out.push_back(s);
    }
  }
  if (out.empty()) throw Error("bench scale: no source images (JPEG or PNG) in the given --source");
  return out;
}

// Crop k of the collection: deterministic in k.
void write_crops(const std::vector<cv::Mat>& sources, int count, const fs::path& dir) {
  fs::create_directories(dir);
  std::mt19937 rng(1234);
  std::uniform_real_distribution<double> scale(0.6, 0.95), pos(0.0, 1.0);
  for (int k = 0; k < count; ++k) {
    const cv::Mat& src = sources[size_t(k) % sources.size()];
    const double s = scale(rng);
    const int w = std::max(16, int(src.cols * s)), h = std::max(16, int(w * 3.0 / 4.0));
    const int cw = std::min(w, src.cols), ch = std::min(h, src.rows);
    const int x = int(pos(rng) * (src.cols - cw)), y = int(pos(rng) * (src.rows - ch));
    cv::Mat crop;
    cv::resize(src(cv::Rect(x, y, cw, ch)), crop, cv::Size(512, 384), 0, 0, cv::INTER_AREA);
    char name[32];
    std::snprintf(name, sizeof name, "crop%05d.jpg", k);
    if (!cv::imwrite((dir / name).string(), crop, {cv::IMWRITE_JPEG_QUALITY, 90}))
      throw Error((dir / name).string() + ": cannot be written");
  }
}

struct RunFigures {
  int status = -1;
  double peak_rss_mib = 0;
  std::vector<std::pair<std::string, double>> stages;  // in the order printed
};

// Runs this binary's `reconstruct` with `args`, output to `log`.
RunFigures run_reconstruct(const std::vector<std::string>& args, const fs::path& log) {
  const std::string self = fs::read_symlink("/proc/self/exe").string();
  std::vector<std::string> argv_s{self, "reconstruct"};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::fflush(stdout);
  const pid_t pid = ::fork();
  if (pid < 0) throw Error("bench scale: cannot start reconstruct");
  if (pid == 0) {
    FILE* f = std::freopen(log.c_str(), "w", stdout);
    if (!f || ::dup2(::fileno(stdout), 2) < 0) ::_exit(127);
    std::vector<char*> argv;
    for (auto& a : argv_s) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execv(self.c_str(), argv.data());
    ::_exit(127);
  }
  int status = 0;
  struct rusage ru {};
  if (::wait4(pid, &status, 0, &ru) != pid) throw Error("bench scale: lost the reconstruct process");
  RunFigures r;
  r.status = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.peak_rss_mib = double(ru.ru_maxrss) / 1024.0;  // kB on Linux
  // The stage table: "stage seconds" then "name value" lines until a blank line.
  std::ifstream in(log);
  std::string line;
  bool in_table = false;
  while (std::getline(in, line)) {
    if (line.rfind("stage ", 0) == 0 && line.find("seconds") != std::string::npos) {
      in_table = true;
      continue;
    }
    if (!in_table) continue;
    if (line.empty()) break;
    const auto cut = line.find_last_of(' ');
    if (cut == std::string::npos) continue;
    std::string name = line.substr(0, cut);
    name.erase(name.find_last_not_of(' ') + 1);
    try {
      r.stages.emplace_back(name, std::stod(line.substr(cut + 1)));
    } catch (...) {
    }
  }
  return r;
}

int scale_bench(const std::vector<std::string>& argv) {
  ScaleBenchSettings s;
  if (scale_bench_flags().parse(argv, s).help) {
    std::printf("%s", scale_bench_flags().usage().c_str());
    return 0;
  }
  if (s.size != 224 && s.size != 512) throw InvalidSetting("size", "size must be 224 or 512");
  std::vector<cv::Mat> sources;
  for (const auto& p : source_images(s.source)) {
    cv::Mat m = cv::imread(p, cv::IMREAD_COLOR);
    if (m.empty()) throw Error(p + ": cannot be decoded");
    sources.push_back(m);
  }
  const fs::path work = s.work;
  fs::create_directories(work);
  std::printf("bench scale: %zu source images, reconstruct --size %d, one process per collection\n", sources.size(),
              s.size);
  std::vector<std::pair<int, RunFigures>> rows;
  for (int n : s.counts) {
    const fs::path images = work / ("images_" + std::to_string(n));
    const fs::path out = work / ("out_" + std::to_string(n));
    fs::remove_all(images);
    fs::remove_all(out);
    write_crops(sources, n, images);
    std::vector<std::string> args{"--size", std::to_string(s.size), "--dust3r", s.dust3r, "--regist3r", s.regist3r,
                                  "--output", out.string(), "--images", images.string()};
    args.insert(args.end() - 2, s.extra.begin(), s.extra.end());
    const fs::path log = work / ("run_" + std::to_string(n) + ".log");
    RunFigures f = run_reconstruct(args, log);
    if (f.status != 0) throw Error("bench scale: reconstruct of " + std::to_string(n) + " images failed (exit " +
                                   std::to_string(f.status) + "), see " + log.string());
    std::printf("%d images: %.1f s, peak host RSS %.0f MiB\n", n,
                f.stages.empty() ? 0.0 : f.stages.back().second, f.peak_rss_mib);
    std::fflush(stdout);
    rows.emplace_back(n, std::move(f));
    if (!s.keep) {
      fs::remove_all(images);
      fs::remove_all(out);
    }
  }
  // The table: one column per stage of the first run.
  std::printf("\n%8s", "images");
  for (const auto& [name, v] : rows.front().second.stages) std::printf(" %11s", name.c_str());
  std::printf(" %14s\n", "peak RSS MiB");
  for (const auto& [n, f] : rows) {
    std::printf("%8d", n);
    std::map<std::string, double> by(f.stages.begin(), f.stages.end());
    for (const auto& [name, v] : rows.front().second.stages)
      std::printf(" %11.2f", by.count(name) ? by[name] : 0.0);
    std::printf(" %14.0f\n", f.peak_rss_mib);
  }
  return 0;
}

}  // namespace

int run_scale_bench(const std::vector<std::string>& argv) { return scale_bench(argv); }

}  // namespace r3::bench
