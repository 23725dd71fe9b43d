// Keyframe selection (keyframes.h) and keyframe pointmaps made elsewhere
// (keyframe_pointmaps.h): what is accepted, and every bad input refused by
// name (file, line, image, tensor) with the setting it belongs to.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/invalid_setting.h"
#include "model/checkpoint/safetensors.h"
#include "pipeline/large_scene/keyframe_pointmaps.h"
#include "pipeline/large_scene/keyframes.h"

namespace fs = std::filesystem;
using namespace r3;

namespace {

// The message and setting of the InvalidSetting `f` throws ("" when none).
template <class F>
std::pair<std::string, std::string> refusal(F&& f) {
  try {
    f();
  } catch (const InvalidSetting& e) {
    return {e.what(), e.setting()};
  }
  return {"", ""};
}

class KeyframeFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("r3_keyframes_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write_text(const std::string& name, const std::string& text) {
    const auto p = dir_ / name;
    std::ofstream(p) << text;
    return p.string();
  }
  // A pointmap file for `names` at W x H: point (i, p) = (i, p, 1), conf 2 + i.
  std::string write_maps(const std::string& name, const std::vector<std::string>& names, int W, int H,
                         std::optional<float> focal = std::nullopt, int pts_w = -1) {
    const int M = int(names.size()), pw = pts_w < 0 ? W : pts_w;
    std::vector<float> pts, conf;
    for (int i = 0; i < M; ++i)
      for (int p = 0; p < H * pw; ++p) pts.insert(pts.end(), {float(i), float(p), 1.0f});
    for (int i = 0; i < M; ++i)
      for (int p = 0; p < H * W; ++p) conf.push_back(2.0f + float(i));
    std::vector<std::pair<std::string, HostTensor>> tensors = {
        {"pts3d", HostTensor::from_floats({M, H, pw, 3}, pts)}, {"conf", HostTensor::from_floats({M, H, W}, conf)}};
    if (focal) tensors.push_back({"focal", HostTensor::from_floats({1}, {*focal})});
    const auto p = (dir_ / name).string();
    write_safetensors(p, tensors, {{"images", nlohmann::json(names).dump()}});
    return p;
  }
  fs::path dir_;
};

}  // namespace

TEST(Keyframes, EquidistantAreTheMiddlesOfEqualParts) {
  EXPECT_EQ(equidistant_keyframes(1, 9), std::vector<int>{4});
  EXPECT_EQ(equidistant_keyframes(3, 9), (std::vector<int>{1, 4, 7}));
  EXPECT_EQ(equidistant_keyframes(2, 7), (std::vector<int>{1, 5}));
  EXPECT_EQ(equidistant_keyframes(5, 5), (std::vector<int>{0, 1, 2, 3, 4}));
  for (int n = 1; n <= 40; n += 3)
    for (int k = 1; k <= n; ++k) {
      const auto kf = equidistant_keyframes(k, n);
      ASSERT_EQ(kf.size(), size_t(k));
      for (int j = 0; j < k; ++j) {
        EXPECT_GE(kf[size_t(j)], j * n / k);  // inside its part [j n/k, (j+1) n/k)
        EXPECT_LT(kf[size_t(j)], (j + 1) * n / k + ((j + 1) * n % k ? 1 : 0));
        if (j) {
          EXPECT_GT(kf[size_t(j)], kf[size_t(j - 1)]);
        }
      }
    }
  EXPECT_EQ(refusal([] { equidistant_keyframes(0, 5); }).second, "keyframes");
  const auto too_many = refusal([] { equidistant_keyframes(6, 5); });
  EXPECT_EQ(too_many.second, "keyframes");
  EXPECT_NE(too_many.first.find("6"), std::string::npos);
}

TEST_F(KeyframeFiles, ListIsReadInItsOrder) {
  const std::vector<std::string> names{"a.jpg", "b.jpg", "c.png", "d.jpg"};
  const auto file = write_text("list.txt", "# keyframes\n  c.png \n\na.jpg\r\n");
  EXPECT_EQ(read_keyframe_list(file, names), (std::vector<int>{2, 0}));
}

TEST_F(KeyframeFiles, ListRefusesUnknownRepeatedAmbiguousAndEmpty) {
  const std::vector<std::string> names{"a.jpg", "b.jpg", "b.jpg", "d.jpg"};
  auto unknown = refusal([&] { read_keyframe_list(write_text("u.txt", "a.jpg\nzz.jpg\n"), names); });
  EXPECT_EQ(unknown.second, "keyframe_list");
  EXPECT_NE(unknown.first.find("u.txt line 2"), std::string::npos) << unknown.first;
  EXPECT_NE(unknown.first.find("zz.jpg"), std::string::npos);
  auto repeated = refusal([&] { read_keyframe_list(write_text("r.txt", "d.jpg\na.jpg\nd.jpg\n"), names); });
  EXPECT_NE(repeated.first.find("line 3"), std::string::npos) << repeated.first;
  EXPECT_NE(repeated.first.find("line 1"), std::string::npos) << repeated.first;
  auto ambiguous = refusal([&] { read_keyframe_list(write_text("b.txt", "b.jpg\n"), names); });
  EXPECT_NE(ambiguous.first.find("2 input images"), std::string::npos) << ambiguous.first;
  auto empty = refusal([&] { read_keyframe_list(write_text("e.txt", "# none\n\n"), names); });
  EXPECT_NE(empty.first.find("names no image"), std::string::npos) << empty.first;
  auto missing = refusal([&] { read_keyframe_list((dir_ / "nope.txt").string(), names); });
  EXPECT_NE(missing.first.find("nope.txt"), std::string::npos) << missing.first;
}

TEST_F(KeyframeFiles, PointmapsOfTheKeyframesInTheirOrder) {
  const auto file = write_maps("maps.safetensors", {"x.jpg", "k1.jpg", "k2.jpg"}, 5, 3, 77.5f);
  const auto maps = read_keyframe_pointmaps(file, {"k2.jpg", "x.jpg"}, 5, 3);
  ASSERT_EQ(maps.pts3d.size(), 2u);
  EXPECT_EQ(maps.pts3d[0][0], 2.0f);  // k2 is image 2 of the file
  EXPECT_EQ(maps.pts3d[1][0], 0.0f);
  EXPECT_EQ(maps.pts3d[0][3 * 14 + 1], 14.0f);
  EXPECT_EQ(maps.conf[0][0], 4.0f);
  ASSERT_TRUE(maps.focal_px);
  EXPECT_DOUBLE_EQ(*maps.focal_px, 77.5);
  EXPECT_FALSE(read_keyframe_pointmaps(write_maps("nofocal.safetensors", {"k1.jpg"}, 5, 3), {"k1.jpg"}, 5, 3).focal_px);
}

TEST_F(KeyframeFiles, PointmapsRefusedByName) {
  const auto file = write_maps("maps.safetensors", {"x.jpg", "k1.jpg"}, 5, 3);
  auto missing = refusal([&] { read_keyframe_pointmaps(file, {"k1.jpg", "k7.jpg", "k9.jpg"}, 5, 3); });
  EXPECT_EQ(missing.second, "keyframe_pointmaps");
  EXPECT_NE(missing.first.find("maps.safetensors"), std::string::npos) << missing.first;
  EXPECT_NE(missing.first.find("2 keyframe(s) missing: k7.jpg, k9.jpg"), std::string::npos) << missing.first;
  auto wrong_size = refusal([&] { read_keyframe_pointmaps(file, {"k1.jpg"}, 6, 3); });
  EXPECT_NE(wrong_size.first.find("pts3d is [2,3,5,3], expected [2,3,6,3]"), std::string::npos) << wrong_size.first;
  auto conf_shape = refusal([&] {
    read_keyframe_pointmaps(write_maps("c.safetensors", {"k1.jpg"}, 5, 3, std::nullopt, 4), {"k1.jpg"}, 4, 3);
  });
  EXPECT_NE(conf_shape.first.find("conf is [1,3,5], expected [1,3,4]"), std::string::npos) << conf_shape.first;

  // NaN points, infinite and negative confidences: named with the image.
  auto tensors_with = [&](const std::string& name, int which, float value) {
    std::vector<float> pts(2 * 15 * 3, 1.0f), conf(2 * 15, 3.0f);
    if (which == 0) pts[15 * 3 + 7] = value;
    if (which == 1) conf[15 + 2] = value;
    const auto p = (dir_ / name).string();
    write_safetensors(p, {{"pts3d", HostTensor::from_floats({2, 3, 5, 3}, pts)}, {"conf", HostTensor::from_floats({2, 3, 5}, conf)}},
                      {{"images", R"(["x.jpg", "k1.jpg"])"}});
    return p;
  };
  auto nan_pts = refusal([&] { read_keyframe_pointmaps(tensors_with("n.safetensors", 0, NAN), {"k1.jpg"}, 5, 3); });
  EXPECT_NE(nan_pts.first.find("keyframe k1.jpg has 1 non-finite pts3d values"), std::string::npos) << nan_pts.first;
  // The same NaN in an image that is not a keyframe is not looked at.
  EXPECT_NO_THROW(read_keyframe_pointmaps(tensors_with("n2.safetensors", 0, NAN), {"x.jpg"}, 5, 3));
  auto inf_conf = refusal([&] { read_keyframe_pointmaps(tensors_with("i.safetensors", 1, INFINITY), {"k1.jpg"}, 5, 3); });
  EXPECT_NE(inf_conf.first.find("k1.jpg has 1 non-finite confidences"), std::string::npos) << inf_conf.first;
  auto negative = refusal([&] { read_keyframe_pointmaps(tensors_with("m.safetensors", 1, -1.0f), {"k1.jpg"}, 5, 3); });
  EXPECT_NE(negative.first.find("k1.jpg has 1 negative confidences"), std::string::npos) << negative.first;

  // No names, no tensor, not a safetensors file, a bad focal.
  const auto no_names = (dir_ / "nonames.safetensors").string();
  write_safetensors(no_names, {{"pts3d", HostTensor::from_floats({1, 3, 5, 3}, std::vector<float>(45, 0.f))}});
  EXPECT_NE(refusal([&] { read_keyframe_pointmaps(no_names, {"k1.jpg"}, 5, 3); }).first.find("no \"images\" list"),
            std::string::npos);
  const auto no_conf = (dir_ / "noconf.safetensors").string();
  write_safetensors(no_conf, {{"pts3d", HostTensor::from_floats({1, 3, 5, 3}, std::vector<float>(45, 0.f))}},
                    {{"images", R"(["k1.jpg"])"}});
  EXPECT_NE(refusal([&] { read_keyframe_pointmaps(no_conf, {"k1.jpg"}, 5, 3); }).first.find("no tensor conf"),
            std::string::npos);
  const auto junk = write_text("junk.safetensors", "not a safetensors file");
  auto junk_refusal = refusal([&] { read_keyframe_pointmaps(junk, {"k1.jpg"}, 5, 3); });
  EXPECT_EQ(junk_refusal.second, "keyframe_pointmaps");
  EXPECT_NE(junk_refusal.first.find("junk.safetensors"), std::string::npos) << junk_refusal.first;
  // A focal as stored (an earlier run's estimate may be 0); whether it can be
  // used is the pipeline's call (choose_keyframes).
  EXPECT_EQ(*read_keyframe_pointmaps(write_maps("f.safetensors", {"k1.jpg"}, 5, 3, -2.0f), {"k1.jpg"}, 5, 3).focal_px, -2.0);
}
