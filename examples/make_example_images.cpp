// Renders the bundled example (examples/room): five views of the synthetic room
// (textured walls, three spheres) from cameras on an arc, as small JPEGs, so that
// a fresh checkout can run the whole pipeline without downloading anything.
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "pipeline/evaluation/synthetic_scene.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_example_images OUT_DIR\n");
    return 2;
  }
  const std::filesystem::path out = argv[1];
  std::filesystem::create_directories(out);
  const r3::SyntheticScene room = r3::SyntheticScene::make_default();
  const int W = 256, H = 192;
  const r3::PinholeCamera camera = r3::PinholeCamera::from_focal(W, H, 200.0);
  // An arc of 100 degrees in front of the spheres, 1.6 from the room's centre.
  for (int i = 0; i < 5; ++i) {
    const double a = (-50.0 + 25.0 * i) * 3.14159265358979 / 180.0;
    const Eigen::Vector3d eye(1.6 * std::sin(a), -0.3, 1.6 * std::cos(a) + 0.4);
    const r3::SyntheticView v = r3::render_synthetic_view(room, camera, r3::look_at(eye, {0, 0.1, 0}, {0, -1, 0}));
    cv::Mat bgr(H, W, CV_8UC3);
    for (int p = 0; p < W * H; ++p)
      bgr.at<cv::Vec3b>(p / W, p % W) = cv::Vec3b(v.rgb[size_t(p) * 3 + 2], v.rgb[size_t(p) * 3 + 1], v.rgb[size_t(p) * 3]);
    char name[32];
    std::snprintf(name, sizeof name, "view%02d.jpg", i + 1);
    if (!cv::imwrite((out / name).string(), bgr, {cv::IMWRITE_JPEG_QUALITY, 85})) {
      std::fprintf(stderr, "cannot write %s\n", (out / name).string().c_str());
      return 1;
    }
    std::printf("wrote %s\n", (out / name).string().c_str());
  }
  return 0;
}
