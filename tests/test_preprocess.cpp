// Image decoding, PIL-exact resampling and the official load_images, checked
// against golden/preprocess (uint8 images bit-identical, shapes exact).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "model/checkpoint/safetensors.h"
#include "pipeline/image/image_io.h"
#include "pipeline/image/pil_resample.h"
#include "pipeline/image/preprocess.h"
#include "tests/support/golden.h"

using namespace r3;
namespace fs = std::filesystem;

namespace {

struct U8Diff {
  size_t differing = 0, over_one = 0, count = 0;
  int max_diff = 0;
};

U8Diff diff_u8(const cv::Mat& rgb, const HostTensor& expected) {
  U8Diff d;
  auto exp = expected.view<uint8_t>();
  d.count = exp.size();
  const size_t n = static_cast<size_t>(rgb.rows) * rgb.cols * 3;
  if (n != exp.size() || !rgb.isContinuous()) {
    d.max_diff = 256;
    return d;
  }
  const uint8_t* p = rgb.ptr<uint8_t>();
  for (size_t i = 0; i < n; ++i) {
    const int diff = std::abs(int(p[i]) - int(exp[i]));
    if (diff > 0) ++d.differing;
    if (diff > 1) ++d.over_one;
    d.max_diff = std::max(d.max_diff, diff);
  }
  return d;
}

// Bit-identical, JPEG included: measured 0 differing values of 16.7 million
// over every golden image in 512, 224 and consistent-shape modes (OpenCV's
// libjpeg-turbo decodes as PIL's does), so the README's "bit-identical" is
// what is held. A differing value prints how many and by how much.
void expect_matches_golden(const PreprocessedImage& img, const SafetensorsFile& gold, const std::string& key) {
  const HostTensor& exp = gold.at(key);
  ASSERT_EQ(exp.shape.size(), 3u) << key;
  ASSERT_EQ(img.height, exp.shape[0]) << key;
  ASSERT_EQ(img.width, exp.shape[1]) << key;
  const U8Diff d = diff_u8(img.rgb, exp);
  EXPECT_EQ(d.differing, 0u) << key << ": " << d.differing << " of " << d.count << " values differ, by up to "
                             << d.max_diff << " levels (" << d.over_one << " by more than one)";
}

std::vector<std::string> golden_files(const std::string& dir) {
  std::ifstream f(dir + "/case.json");
  const auto j = nlohmann::json::parse(f);
  std::vector<std::string> files;
  for (const auto& n : j.at("files")) files.push_back(n.get<std::string>());
  return files;
}

fs::path fresh_dir(const std::string& name) {
  fs::path dir = fs::temp_directory_path() / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// Naive floating-point separable resampling with the same taps, for a sanity bound.
double kernel(double x, bool lanczos) {
  auto sinc = [](double v) { return v == 0 ? 1.0 : std::sin(M_PI * v) / (M_PI * v); };
  if (lanczos) return (x >= -3 && x < 3) ? sinc(x) * sinc(x / 3) : 0.0;
  x = std::fabs(x);
  if (x < 1) return (1.5 * x - 2.5) * x * x + 1;
  if (x < 2) return (((x - 5) * x + 8) * x - 4) * -0.5;
  return 0;
}
std::vector<std::vector<std::pair<int, double>>> ref_taps(int in, int out, bool lanczos) {
  std::vector<std::vector<std::pair<int, double>>> taps(out);
  const double scale = double(in) / out, fs = std::max(scale, 1.0), support = (lanczos ? 3 : 2) * fs;
  for (int o = 0; o < out; ++o) {
    const double c = (o + 0.5) * scale;
    double sum = 0;
    for (int i = std::max(0, int(std::floor(c - support - 1))); i < std::min(in, int(c + support + 2)); ++i) {
      const double w = kernel((i - c + 0.5) / fs, lanczos);
      if (w != 0) taps[o].push_back({i, w}), sum += w;
    }
    for (auto& t : taps[o]) t.second /= sum;
  }
  return taps;
}

}  // namespace

TEST(PilResample, MatchesFloatReferenceWithinRounding) {
  // A horizontal-only, a vertical-only, and a two-pass resize, up and down, on a
  // smooth image where the uint8 intermediate can only cost rounding.
  cv::Mat src(37, 53, CV_8UC3);
  for (int y = 0; y < src.rows; ++y)
    for (int x = 0; x < src.cols; ++x)
      for (int c = 0; c < 3; ++c)
        src.at<cv::Vec3b>(y, x)[c] = uint8_t(127 + 100 * std::sin(0.11 * x + 0.07 * y + c));
  const int sizes[][2] = {{53, 20}, {31, 37}, {19, 64}, {90, 11}, {200, 150}};
  for (bool lanczos : {false, true}) {
    for (const auto& s : sizes) {
      const cv::Mat out = pil_resize(src, s[0], s[1], lanczos ? ResampleFilter::Lanczos : ResampleFilter::Bicubic);
      ASSERT_EQ(out.cols, s[0]);
      ASSERT_EQ(out.rows, s[1]);
      const auto tx = ref_taps(src.cols, s[0], lanczos), ty = ref_taps(src.rows, s[1], lanczos);
      int worst = 0;
      for (int y = 0; y < s[1]; ++y)
        for (int x = 0; x < s[0]; ++x)
          for (int c = 0; c < 3; ++c) {
            double v = 0;
            for (auto [iy, wy] : ty[y]) {
              double row = 0;
              for (auto [ix, wx] : tx[x]) row += wx * src.at<cv::Vec3b>(iy, ix)[c];
              v += wy * row;
            }
            worst = std::max(worst, int(std::lround(std::fabs(std::clamp(v, 0.0, 255.0) - out.at<cv::Vec3b>(y, x)[c]))));
          }
      EXPECT_LE(worst, 1) << "lanczos=" << lanczos << " " << s[0] << "x" << s[1];
    }
  }
  EXPECT_EQ(cv::norm(pil_resize(src, 53, 37, ResampleFilter::Lanczos), src, cv::NORM_INF), 0.0);
  EXPECT_THROW(pil_resize(src, 0, 5, ResampleFilter::Bicubic), Error);
  EXPECT_THROW(pil_resize(cv::Mat(), 5, 5, ResampleFilter::Bicubic), Error);
}

TEST(Preprocess, PlanFollowsOfficialRules) {
  // The official crop rules' typical outputs: 4:3 -> 512x384, 3:2 -> 512x341 -> 512x336, square -> 512x384.
  auto p = plan_resize_crop(1200, 800, 512);
  EXPECT_EQ(p.resized_w, 512);
  EXPECT_EQ(p.resized_h, 341);
  EXPECT_EQ(p.crop_w, 512);
  EXPECT_EQ(p.crop_h, 336);
  EXPECT_TRUE(p.lanczos);
  p = plan_resize_crop(300, 300, 512);
  EXPECT_FALSE(p.lanczos);
  EXPECT_EQ(p.crop_w, 512);
  EXPECT_EQ(p.crop_h, 384);
  EXPECT_EQ(plan_resize_crop(300, 300, 512, /*square_ok=*/true).crop_h, 512);
  // Python round() is half-to-even: 33 * 512 / 1024 = 16.5 -> 16, 35 * 512 / 1024 = 17.5 -> 18.
  EXPECT_EQ(plan_resize_crop(1024, 33, 512).resized_h, 16);
  EXPECT_EQ(plan_resize_crop(1024, 35, 512).resized_h, 18);
  EXPECT_THROW(plan_resize_crop(1024, 5, 512), Error);  // 512x2: empty crop
  p = plan_resize_crop(640, 480, 224);
  EXPECT_EQ(p.resized_h, 224);
  EXPECT_EQ(p.crop_w, 224);
  EXPECT_EQ(p.crop_h, 224);
  EXPECT_EQ(p.crop_x, 149 - 112);
}

TEST(Preprocess, NetworkInputIsExact) {
  cv::Mat rgb(1, 86, CV_8UC3);
  for (int i = 0; i < 86 * 3; ++i) rgb.ptr<uint8_t>()[i] = uint8_t(std::min(i, 255));
  const auto chw = rgb_to_network_input(rgb);
  ASSERT_EQ(chw.size(), 86u * 3);
  for (int c = 0; c < 3; ++c)
    for (int x = 0; x < 86; ++x) {
      const float u8 = float(std::min(x * 3 + c, 255));
      const float t = u8 / 255.f;          // ToTensor
      const float expect = (t - 0.5f) / 0.5f;  // Normalize
      EXPECT_EQ(chw[c * 86 + x], expect);
    }
  EXPECT_EQ(chw[0], -1.f);
  EXPECT_EQ(chw[2 * 86 + 85], 1.f);
}

TEST(Preprocess, PixelMappingComposesResizeCropAndSquash) {
  cv::Mat rgb(480, 640, CV_8UC3, cv::Scalar(1, 2, 3));
  const PreprocessedImage img = preprocess_image(rgb, 512, false, 400, 300);
  const PixelMapping& m = img.to_original;
  EXPECT_EQ(m.resized_w, 512);
  EXPECT_EQ(m.crop_w, 512);
  EXPECT_EQ(m.final_w, 400);
  // Processed pixel-centre edges map onto the crop edges in original pixels.
  const Eigen::Vector2d tl = m.to_original({-0.5, -0.5}), br = m.to_original({399.5, 299.5});
  EXPECT_NEAR(tl.x(), -0.5, 1e-9);
  EXPECT_NEAR(br.x(), 639.5, 1e-9);
  EXPECT_NEAR(tl.y(), -0.5, 1e-9);
  EXPECT_NEAR(br.y(), 479.5, 1e-9);
  const PreprocessedImage sq = preprocess_image(cv::Mat(100, 100, CV_8UC3), 512);  // crop 512x384 of 512x512
  EXPECT_NEAR(sq.to_original.to_original({-0.5, -0.5}).y(), 64 * 100.0 / 512 - 0.5, 1e-9);
}

TEST(ImageIo, ListsFolderInCodePointOrder) {
  const fs::path dir = fresh_dir("r3_list_images");
  cv::Mat px(2, 2, CV_8UC3, cv::Scalar(0, 0, 255));
  for (const char* n : {"b.png", "B.PNG", "a.jpg", "\xc3\xa9.png", "A.jpeg", "z.tiff"})
    cv::imwrite((dir / n).string(), px);
  std::ofstream(dir / "notes.txt") << "x";
  fs::create_directories(dir / "sub.png");
  std::vector<std::string> names;
  for (const auto& p : list_images(dir.string())) names.push_back(fs::path(p).filename().string());
  EXPECT_EQ(names, (std::vector<std::string>{"A.jpeg", "B.PNG", "a.jpg", "b.png", "z.tiff", "\xc3\xa9.png"}));
  const cv::Mat rgb = read_image_rgb((dir / "b.png").string());
  ASSERT_EQ(rgb.type(), CV_8UC3);
  EXPECT_EQ(rgb.at<cv::Vec3b>(0, 0), cv::Vec3b(255, 0, 0));  // stored BGR red -> RGB red
  const auto resolved = resolve_image_inputs({(dir / "z.tiff").string(), dir.string()});
  EXPECT_EQ(resolved.size(), 7u);
  EXPECT_EQ(fs::path(resolved[0]).filename(), "z.tiff");
}

TEST(ImageIo, ErrorsNameTheFile) {
  const fs::path dir = fresh_dir("r3_bad_images");
  std::ofstream(dir / "broken.jpg") << "this is not a jpeg";
  std::ofstream(dir / "empty.png");
  for (const char* n : {"broken.jpg", "empty.png", "missing.png"}) {
    const std::string path = (dir / n).string();
    try {
      read_image_rgb(path);
      ADD_FAILURE() << "no error for " << n;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(n), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(list_images((dir / "nope").string()), Error);
  const fs::path empty = fresh_dir("r3_empty_images");
  std::ofstream(empty / "readme.md") << "no images";
  EXPECT_THROW(list_images(empty.string()), Error);
  EXPECT_THROW(resolve_image_inputs({(empty / "readme.md").string()}), Error);
  EXPECT_THROW(load_images({(dir / "broken.jpg").string()}, 512), Error);
}

TEST(Preprocess, GoldenSingleImages) {
  R3_REQUIRE_GOLDEN(dir, "preprocess");
  const auto gold = SafetensorsFile::open(dir + "/expected.safetensors");
  for (const std::string& file : golden_files(dir)) {
    for (int size : {512, 224}) {
      SCOPED_TRACE(file + " @" + std::to_string(size));
      const auto imgs = load_images({dir + "/" + file}, size, false);
      ASSERT_EQ(imgs.size(), 1u);
      const std::string key = std::to_string(size) + "/" + file;
      auto ts = gold.at(key + "/true_shape").view<int32_t>();
      EXPECT_EQ(imgs[0].height, ts[0]);
      EXPECT_EQ(imgs[0].width, ts[1]);
      expect_matches_golden(imgs[0], gold, key);
    }
  }
}

TEST(Preprocess, GoldenConsistentShape) {
  R3_REQUIRE_GOLDEN(dir, "preprocess");
  const auto gold = SafetensorsFile::open(dir + "/expected.safetensors");
  std::vector<std::string> paths;
  for (const auto& f : golden_files(dir)) paths.push_back(dir + "/" + f);
  std::vector<std::string> warnings;
  const auto imgs = load_images(paths, 512, true, &warnings);
  ASSERT_EQ(imgs.size(), paths.size());
  for (const auto& img : imgs) {
    SCOPED_TRACE(img.name);
    expect_matches_golden(img, gold, "512c/" + img.name);
    EXPECT_EQ(img.chw.size(), size_t(3) * img.width * img.height);
  }
  // The portrait and square images are squashed to the first (landscape) image's shape.
  bool warned_portrait = false;
  for (const auto& w : warnings) warned_portrait |= w.find("gen_portrait.png") != std::string::npos;
  EXPECT_TRUE(warned_portrait);
}
