// `regist3r bench export`: write_reconstruction on a large synthetic
// reconstruction (N images, every pixel above the confidence threshold, so
// every pixel is a point of every export), timed, with this process's RSS
// before the export and its peak (ru_maxrss) after: their difference is the
// export's own memory (run it in a fresh process: the peak is a process
// high-water mark). The writer before the exports streamed is kept only as
// test_streamed_export's byte-for-byte reference (tests/support/); the README
// has the figures of the two side by side.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "pipeline/evaluation/synthetic_scene.h"
#include "pipeline/reconstruction_output.h"
#include "tools/bench/bench.h"
#include "tools/flag_set.h"
#include "tools/host_memory.h"

namespace r3::bench {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct ExportBenchSettings {
  size_t images = 1000;
  int size = 224;
  std::string exports = "all";
  std::string out = "bench_export_out";
  bool keep = false;
};

size_t current_rss_bytes() {
  std::ifstream statm("/proc/self/statm");
  size_t pages = 0, resident = 0;
  statm >> pages >> resident;
  return resident * size_t(::sysconf(_SC_PAGESIZE));
}

// n images of size x size on a ring around the origin, each pointmap a tilted
// plane in front of its camera, raw confidence 10 (above the default 6), colours
// a gradient: cheap to make, every pixel exported.
Reconstruction synthetic_reconstruction(size_t n, int size) {
  Reconstruction rec;
  const int W = size, H = size;
  const auto world_from_cams = synthetic_camera_ring(int(n), 2.0, 0.2, Eigen::Vector3d::Zero());
  std::vector<int> parent(n);
  rec.images.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    PreprocessedImage im;
    im.name = "view" + std::to_string(i) + ".jpg";
    im.width = W;
    im.height = H;
    im.rgb = cv::Mat(H, W, CV_8UC3);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        uint8_t* p = im.rgb.ptr<uint8_t>(y, x);
        p[0] = uint8_t(x * 255 / W);
        p[1] = uint8_t(y * 255 / H);
        p[2] = uint8_t(i * 37);
      }
    im.to_original = PixelMapping{W, H, W, H, 0, 0, W, H, W, H};
    rec.images.push_back(std::move(im));
    const Rigid3d& world_from_cam = world_from_cams[i];
    std::vector<float> pts(size_t(W) * H * 3);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const double z = 1.5 + 0.3 * x / W;
        const Eigen::Vector3d cam((x - 0.5 * W) / (0.9 * W) * z, (y - 0.5 * H) / (0.9 * W) * z, z);
        const Eigen::Vector3d w = world_from_cam * cam;
        for (int c = 0; c < 3; ++c) pts[(size_t(y) * W + x) * 3 + c] = float(w[c]);
      }
    rec.pts3d.push_back(std::move(pts));
    rec.conf.push_back(std::vector<float>(size_t(W) * H, 10.f));
    PnpResult pose;
    pose.ok = true;
    pose.world_from_cam = world_from_cam;
    pose.cam_from_world = world_from_cam.inverse();
    rec.poses.push_back(pose);
    parent[i] = int(i) - 1;
  }
  rec.tree = tree_from_parents(parent);
  rec.focal_px = 0.9 * W;
  return rec;
}

int export_bench(const std::vector<std::string>& argv) {
  using S = ExportBenchSettings;
  using Flag = tools::FlagSpec<S>;
  const tools::FlagSet<S> flags(
      "bench export", "",
      "Writes a synthetic reconstruction of N images (every pixel a point) with write_reconstruction and prints the "
      "seconds, the RSS before the export, the peak RSS and the output's size.",
      {Flag{"images", "N", "1000", "images in the reconstruction",
            [](S& s, const std::string& v) { s.images = tools::parse_count(v); }},
       Flag{"size", "S", "224", "image width and height, pixels",
            [](S& s, const std::string& v) { s.size = tools::parse_int(v); }},
       Flag{"exports", "LIST", "all", "as `reconstruct --exports`", [](S& s, const std::string& v) { s.exports = v; }},
       Flag{"out", "DIR", "bench_export_out", "the output folder (replaced)",
            [](S& s, const std::string& v) { s.out = v; }},
       Flag{"keep", "", "", "keep the output folder", [](S& s, const std::string&) { s.keep = true; }}});
  S s;
  const auto parsed = flags.parse(argv, s);
  if (parsed.help) {
    std::printf("%s", flags.usage().c_str());
    return 0;
  }
  if (s.images < 2) throw InvalidSetting("images", "the benchmark needs at least 2 images");
  if (s.size < 8) throw InvalidSetting("size", "the benchmark needs images of at least 8x8 pixels");

  auto t = Clock::now();
  const Reconstruction rec = synthetic_reconstruction(s.images, s.size);
  std::printf("synthetic reconstruction: %zu images of %dx%d (%.1f s)\n", s.images, s.size, s.size,
              std::chrono::duration<double>(Clock::now() - t).count());
  OutputOptions opt;
  opt.exports = parse_output_formats(s.exports);
  opt.overwrite = true;
  if (const std::string note = opt.skip_viewer_without_three_js(); !note.empty() && s.exports == "all")
    std::printf("%s\n", note.c_str());
  const size_t rss_before = current_rss_bytes(), peak_before = peak_rss_bytes();
  t = Clock::now();
  write_reconstruction(rec, s.out, opt);
  const double seconds = std::chrono::duration<double>(Clock::now() - t).count();
  const size_t peak = peak_rss_bytes();
  uint64_t bytes = 0;
  for (const auto& e : fs::recursive_directory_iterator(s.out))
    if (e.is_regular_file()) bytes += e.file_size();
  const double mb = 1024.0 * 1024.0;
  std::printf("exports %s: %.2f s, output %.1f MB\n", s.exports.c_str(), seconds,
              double(bytes) / mb);
  std::printf("RSS before the export %.1f MB (peak so far %.1f MB), peak after %.1f MB: the export added %.1f MB\n",
              double(rss_before) / mb, double(peak_before) / mb, double(peak) / mb,
              double(peak > rss_before ? peak - rss_before : 0) / mb);
  if (!s.keep) fs::remove_all(s.out);
  return 0;
}

}  // namespace

int run_export_bench(const std::vector<std::string>& argv) { return export_bench(argv); }

}  // namespace r3::bench
