// The image decoders: the same pixels as OpenCV's imdecode (the decoder
// before them) for valid files of every kind we could make, EXIF orientation
// included; truncated, corrupt, mislabelled and oversized files refused by
// name; the header probe; folders with files that are not images.
#include <gtest/gtest.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

#include <png.h>
#include <unistd.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "pipeline/image/exif_orientation.h"
#include "pipeline/image/image_io.h"
#include "pipeline/image/image_probe.h"
#include "pipeline/image/preprocess.h"
#include "tests/support/golden.h"

using namespace r3;
namespace fs = std::filesystem;

namespace {

using Bytes = std::vector<uint8_t>;

// A colour picture with edges and noise (so that JPEG data is not trivially small).
cv::Mat test_picture(int w, int h, int seed = 1) {
  cv::Mat bgr(h, w, CV_8UC3);
  std::mt19937 rng{uint32_t(seed)};
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        bgr.at<cv::Vec3b>(y, x)[c] = uint8_t((x * (c + 1) + y * (3 - c)) / 3 + ((x / 16 + y / 16) % 2) * 60 + rng() % 24);
  return bgr;
}

Bytes encode(const std::string& ext, const cv::Mat& m, const std::vector<int>& params = {}) {
  Bytes out;
  EXPECT_TRUE(cv::imencode(ext, m, out, params)) << ext;
  return out;
}

// Today's decoder: OpenCV's imdecode, in RGB.
cv::Mat opencv_rgb(const Bytes& b) {
  cv::Mat bgr = cv::imdecode(b, cv::IMREAD_COLOR), rgb;
  if (bgr.empty()) return bgr;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

bool identical(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

// A TIFF-structured EXIF block holding only the orientation.
Bytes exif_block(int orientation, bool little_endian) {
  const uint8_t o = uint8_t(orientation);
  if (little_endian) return {'I', 'I', 42, 0, 8, 0, 0, 0, 1, 0, 0x12, 0x01, 3, 0, 1, 0, 0, 0, o, 0, 0, 0, 0, 0, 0, 0};
  return {'M', 'M', 0, 42, 0, 0, 0, 8, 0, 1, 0x01, 0x12, 0, 3, 0, 0, 0, 1, 0, o, 0, 0, 0, 0, 0, 0};
}

// `jpeg` with an EXIF APP1 segment after its APP0 (JFIF) segment.
Bytes with_exif(const Bytes& jpeg, int orientation, bool little_endian) {
  size_t at = 2;
  if (jpeg[2] == 0xFF && jpeg[3] == 0xE0) at = 4 + (size_t(jpeg[4]) << 8 | jpeg[5]);
  Bytes payload = {'E', 'x', 'i', 'f', 0, 0};
  const Bytes t = exif_block(orientation, little_endian);
  payload.insert(payload.end(), t.begin(), t.end());
  const size_t len = payload.size() + 2;
  Bytes seg = {0xFF, 0xE1, uint8_t(len >> 8), uint8_t(len & 0xFF)};
  seg.insert(seg.end(), payload.begin(), payload.end());
  Bytes out(jpeg.begin(), jpeg.begin() + std::ptrdiff_t(at));
  out.insert(out.end(), seg.begin(), seg.end());
  out.insert(out.end(), jpeg.begin() + std::ptrdiff_t(at), jpeg.end());
  return out;
}

// A PNG written with libpng directly, for what OpenCV does not write: palettes
// with transparency, interlacing, gray + alpha, eXIf chunks.
struct PngSpec {
  int width = 23, height = 17, bit_depth = 8, color_type = PNG_COLOR_TYPE_RGB;
  bool interlaced = false;
  int exif_orientation = 0;  // 0: no eXIf chunk
};

void append_bytes(png_structp png, png_bytep data, size_t n) {
  auto* out = static_cast<Bytes*>(png_get_io_ptr(png));
  out->insert(out->end(), data, data + n);
}

Bytes write_png(const PngSpec& spec) {
  Bytes out;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(png);
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    ADD_FAILURE() << "libpng could not write the test image";
    return {};
  }
  png_set_write_fn(png, &out, append_bytes, nullptr);
  png_set_IHDR(png, info, png_uint_32(spec.width), png_uint_32(spec.height), spec.bit_depth, spec.color_type,
               spec.interlaced ? PNG_INTERLACE_ADAM7 : PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  std::vector<png_color> palette(16);
  std::vector<png_byte> alpha(16);
  if (spec.color_type == PNG_COLOR_TYPE_PALETTE) {
    for (int i = 0; i < 16; ++i) {
      palette[size_t(i)] = {png_byte(i * 16), png_byte(255 - i * 9), png_byte((i * 77) & 255)};
      alpha[size_t(i)] = png_byte(i * 17);
    }
    png_set_PLTE(png, info, palette.data(), 16);
    png_set_tRNS(png, info, alpha.data(), 16, nullptr);
  }
  Bytes exif;
  if (spec.exif_orientation) {
    exif = exif_block(spec.exif_orientation, false);
    png_set_eXIf_1(png, info, png_uint_32(exif.size()), exif.data());
  }
  png_write_info(png, info);
  const int channels = spec.color_type == PNG_COLOR_TYPE_RGB         ? 3
                       : spec.color_type == PNG_COLOR_TYPE_RGBA      ? 4
                       : spec.color_type == PNG_COLOR_TYPE_GRAY_ALPHA ? 2
                                                                      : 1;
  const size_t row_bytes = (size_t(spec.width) * size_t(channels) * size_t(spec.bit_depth) + 7) / 8;
  std::vector<Bytes> rows(size_t(spec.height), Bytes(row_bytes));
  std::mt19937 rng(7);
  for (auto& r : rows)
    for (auto& v : r) v = uint8_t(rng());
  if (spec.color_type == PNG_COLOR_TYPE_PALETTE && spec.bit_depth == 8)
    for (auto& r : rows)
      for (auto& v : r) v &= 15;  // indices into the 16 colours
  std::vector<png_bytep> pointers;
  for (auto& r : rows) pointers.push_back(r.data());
  png_write_image(png, pointers.data());
  png_write_end(png, nullptr);  // with info, libpng 1.6.39 writes the eXIf chunk a second time
  png_destroy_write_struct(&png, &info);
  return out;
}

std::string decode_error(const Bytes& b) {
  try {
    decode_image(b);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

fs::path fresh_dir(const std::string& name) {
  fs::path dir = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

void write_file(const fs::path& p, const Bytes& b) {
  std::ofstream f(p, std::ios::binary);
  f.write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

// The PNG chunk CRC (for hand-made headers).
uint32_t crc32_of(const uint8_t* p, size_t n) {
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return ~c;
}

void put_be32(uint8_t* p, uint32_t v) {
  p[0] = uint8_t(v >> 24);
  p[1] = uint8_t(v >> 16);
  p[2] = uint8_t(v >> 8);
  p[3] = uint8_t(v);
}

// A PNG of w x h whose IHDR is rewritten to say `claimed_w` x `claimed_h` (CRC fixed).
Bytes png_claiming(int claimed_w, int claimed_h) {
  Bytes b = encode(".png", test_picture(8, 8));
  put_be32(&b[16], uint32_t(claimed_w));
  put_be32(&b[20], uint32_t(claimed_h));
  put_be32(&b[29], crc32_of(&b[12], 17));
  return b;
}

// A JPEG whose frame header says `claimed_w` x `claimed_h`.
Bytes jpeg_claiming(int claimed_w, int claimed_h) {
  Bytes b = encode(".jpg", test_picture(16, 16));
  for (size_t i = 2; i + 9 < b.size(); ++i)
    if (b[i] == 0xFF && b[i + 1] == 0xC0) {
      b[i + 5] = uint8_t(claimed_h >> 8), b[i + 6] = uint8_t(claimed_h);
      b[i + 7] = uint8_t(claimed_w >> 8), b[i + 8] = uint8_t(claimed_w);
      return b;
    }
  ADD_FAILURE() << "no SOF0 in the test JPEG";
  return b;
}

// The offset of the first byte of JPEG entropy-coded data (after the SOS header).
size_t scan_start(const Bytes& b) {
  for (size_t i = 2; i + 3 < b.size(); ++i)
    if (b[i] == 0xFF && b[i + 1] == 0xDA) return i + 2 + (size_t(b[i + 2]) << 8 | b[i + 3]);
  ADD_FAILURE() << "no SOS";
  return 0;
}

}  // namespace

TEST(ImageDecoding, JpegPixelsAreOpenCvs) {
  const cv::Mat pic = test_picture(61, 45);
  cv::Mat gray;
  cv::cvtColor(pic, gray, cv::COLOR_BGR2GRAY);
  const std::vector<std::pair<std::string, Bytes>> cases = {
      {"4:2:0 q95", encode(".jpg", pic)},
      {"4:4:4", encode(".jpg", pic, {cv::IMWRITE_JPEG_LUMA_QUALITY, 90, cv::IMWRITE_JPEG_CHROMA_QUALITY, 80})},
      {"q30", encode(".jpg", pic, {cv::IMWRITE_JPEG_QUALITY, 30})},
      {"progressive", encode(".jpg", pic, {cv::IMWRITE_JPEG_PROGRESSIVE, 1})},
      {"optimized", encode(".jpg", pic, {cv::IMWRITE_JPEG_OPTIMIZE, 1})},
      {"restart markers", encode(".jpg", pic, {cv::IMWRITE_JPEG_RST_INTERVAL, 2})},
      {"grayscale", encode(".jpg", gray)},
      {"1x1", encode(".jpg", test_picture(1, 1))},
  };
  for (const auto& [what, bytes] : cases) {
    SCOPED_TRACE(what);
    const DecodedImage d = decode_image(bytes);
    EXPECT_TRUE(identical(d.rgb, opencv_rgb(bytes)));
    EXPECT_TRUE(d.warnings.empty()) << d.warnings[0];
  }
}

TEST(ImageDecoding, ExifOrientationAsOpenCv) {
  const Bytes plain = encode(".jpg", test_picture(40, 24));
  const cv::Mat upright = opencv_rgb(plain);
  for (bool le : {true, false})
    for (int o = 1; o <= 8; ++o) {
      SCOPED_TRACE("orientation " + std::to_string(o) + (le ? " II" : " MM"));
      const Bytes b = with_exif(plain, o, le);
      EXPECT_EQ(exif_orientation(exif_block(o, le)), o);
      const cv::Mat ours = decode_image(b).rgb;
      EXPECT_TRUE(identical(ours, opencv_rgb(b)));
      EXPECT_EQ(ours.cols, o >= 5 ? 24 : 40);
      if (o == 1) {
        EXPECT_TRUE(identical(ours, upright));
      }
    }
  // Orientation 6 (camera turned clockwise): the stored top-left pixel ends top-right.
  const cv::Mat six = decode_image(with_exif(plain, 6, true)).rgb;
  EXPECT_EQ(six.at<cv::Vec3b>(0, six.cols - 1), upright.at<cv::Vec3b>(0, 0));
  // A damaged EXIF block is ignored, not an error.
  Bytes bad = exif_block(6, true);
  bad[4] = 0xF0;  // IFD offset past the end
  EXPECT_EQ(exif_orientation(bad), 1);
  EXPECT_EQ(exif_orientation(exif_block(9, true)), 1);
  EXPECT_EQ(exif_orientation(Bytes{'I', 'I', 42, 0}), 1);
}

TEST(ImageDecoding, PngPixelsAreOpenCvs) {
  const cv::Mat pic = test_picture(29, 19);
  cv::Mat gray, bgra, deep;
  cv::cvtColor(pic, gray, cv::COLOR_BGR2GRAY);
  cv::cvtColor(pic, bgra, cv::COLOR_BGR2BGRA);
  pic.convertTo(deep, CV_16UC3, 257.0, 3);
  cv::Mat gray_deep;
  gray.convertTo(gray_deep, CV_16UC1, 250.0);
  std::vector<std::pair<std::string, Bytes>> cases = {
      {"rgb", encode(".png", pic)},
      {"rgba", encode(".png", bgra)},
      {"gray", encode(".png", gray)},
      {"rgb 16-bit", encode(".png", deep)},
      {"gray 16-bit", encode(".png", gray_deep)},
      {"bilevel", encode(".png", gray, {cv::IMWRITE_PNG_BILEVEL, 1})},
  };
  PngSpec s;
  s.color_type = PNG_COLOR_TYPE_PALETTE;
  cases.push_back({"palette + tRNS", write_png(s)});
  s.bit_depth = 4;
  cases.push_back({"4-bit palette", write_png(s)});
  s = PngSpec{};
  s.color_type = PNG_COLOR_TYPE_GRAY_ALPHA;
  cases.push_back({"gray + alpha", write_png(s)});
  s = PngSpec{};
  s.color_type = PNG_COLOR_TYPE_GRAY;
  s.bit_depth = 2;
  cases.push_back({"2-bit gray", write_png(s)});
  s = PngSpec{};
  s.interlaced = true;
  cases.push_back({"interlaced", write_png(s)});
  s.exif_orientation = 6;
  cases.push_back({"eXIf orientation 6", write_png(s)});
  for (const auto& [what, bytes] : cases) {
    SCOPED_TRACE(what);
    const DecodedImage d = decode_image(bytes);
    EXPECT_TRUE(identical(d.rgb, opencv_rgb(bytes)));
    EXPECT_TRUE(d.warnings.empty()) << d.warnings[0];
  }
  EXPECT_EQ(decode_image(cases.back().second).rgb.cols, 17);  // turned upright
}

// The golden images (photos, a gray and an RGBA PNG, EXIF orientation 6) decode as before.
TEST(ImageDecoding, GoldenImagesDecodeAsBefore) {
  R3_REQUIRE_GOLDEN(dir, "preprocess");
  int n = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (!is_supported_image_name(entry.path().filename().string())) continue;
    SCOPED_TRACE(entry.path().filename().string());
    std::ifstream f(entry.path(), std::ios::binary);
    const Bytes b((std::istreambuf_iterator<char>(f)), {});
    EXPECT_TRUE(identical(decode_image(b).rgb, opencv_rgb(b)));
    ++n;
  }
  EXPECT_GE(n, 10);
}

TEST(ImageDecoding, ProbeReadsEveryFormatsHeader) {
  const cv::Mat pic = test_picture(37, 21);
  const std::vector<std::pair<std::string, ImageFormat>> formats = {
      {".jpg", ImageFormat::Jpeg}, {".png", ImageFormat::Png}, {".webp", ImageFormat::WebP},
      {".bmp", ImageFormat::Bmp}, {".tiff", ImageFormat::Tiff}};
  for (const auto& [ext, format] : formats) {
    SCOPED_TRACE(ext);
    const Bytes b = encode(ext, pic);
    const ImageHeader h = probe_image(b);
    EXPECT_EQ(h.format, format);
    EXPECT_EQ(h.width, 37);
    EXPECT_EQ(h.height, 21);
    EXPECT_TRUE(identical(decode_image(b).rgb, opencv_rgb(b)));
  }
  const Bytes lossless = encode(".webp", pic, {cv::IMWRITE_WEBP_QUALITY, 101});  // VP8L
  EXPECT_EQ(probe_image(lossless).width, 37);
  EXPECT_EQ(probe_image(lossless).height, 21);
}

TEST(ImageDecoding, TruncatedFilesAreErrors) {
  const Bytes jpeg = encode(".jpg", test_picture(640, 480));
  ASSERT_GT(jpeg.size(), 20000u);
  // Measured before: the first 5,000 bytes decoded to a mostly grey picture without a word.
  EXPECT_FALSE(opencv_rgb(Bytes(jpeg.begin(), jpeg.begin() + 5000)).empty());
  for (size_t keep : {size_t(5000), jpeg.size() / 2, jpeg.size() - 2 /* only the EOI marker lost */}) {
    SCOPED_TRACE(keep);
    const std::string e = decode_error(Bytes(jpeg.begin(), jpeg.begin() + std::ptrdiff_t(keep)));
    EXPECT_NE(e.find("image file is truncated"), std::string::npos) << e;
    EXPECT_NE(e.find("Premature end of JPEG file"), std::string::npos) << e;
  }
  const Bytes progressive = encode(".jpg", test_picture(640, 480), {cv::IMWRITE_JPEG_PROGRESSIVE, 1});
  EXPECT_NE(decode_error(Bytes(progressive.begin(), progressive.begin() + 9000)).find("truncated"), std::string::npos);
  // Cut inside the header: the probe says so.
  EXPECT_NE(decode_error(Bytes(jpeg.begin(), jpeg.begin() + 100)).find("cut off"), std::string::npos);

  const Bytes png = encode(".png", test_picture(300, 200));
  for (size_t keep : {size_t(40), size_t(2000), png.size() / 2, png.size() - 12 /* IEND lost */}) {
    SCOPED_TRACE(keep);
    const std::string e = decode_error(Bytes(png.begin(), png.begin() + std::ptrdiff_t(keep)));
    EXPECT_NE(e.find("image file is truncated"), std::string::npos) << e;
  }
  EXPECT_NE(decode_error(Bytes(png.begin(), png.begin() + 20)).find("cut off"), std::string::npos);
}

TEST(ImageDecoding, CorruptDataIsAnError) {
  const Bytes jpeg = encode(".jpg", test_picture(320, 240));
  const size_t scan = scan_start(jpeg);
  // An end-of-image marker in the middle of the scan: libjpeg would fill the rest with grey.
  Bytes cut = jpeg;
  cut[scan + (jpeg.size() - scan) / 2] = 0xFF;
  cut[scan + (jpeg.size() - scan) / 2 + 1] = 0xD9;
  std::string e = decode_error(cut);
  EXPECT_NE(e.find("corrupt or unsupported JPEG"), std::string::npos) << e;
  EXPECT_NE(e.find("Corrupt JPEG data"), std::string::npos) << e;
  // A damaged frame header (12 components).
  Bytes header = jpeg;
  for (size_t i = 2; i + 10 < header.size(); ++i)
    if (header[i] == 0xFF && header[i + 1] == 0xC0) header[i + 9] = 12;
  EXPECT_NE(decode_error(header).find("corrupt or unsupported JPEG"), std::string::npos);
  // PNG: one flipped bit in the image data fails its CRC.
  Bytes png = encode(".png", test_picture(64, 64));
  png[png.size() / 2] ^= 0x10;
  e = decode_error(png);
  EXPECT_NE(e.find("corrupt or unsupported PNG"), std::string::npos) << e;
  EXPECT_NE(e.find("CRC"), std::string::npos) << e;
  // Not an image at all, whatever the name says.
  const std::string text = "this is a text file, not a picture\n";
  EXPECT_NE(decode_error(Bytes(text.begin(), text.end())).find("not a JPEG, PNG, WebP, BMP or TIFF file"),
            std::string::npos);
  EXPECT_NE(decode_error(Bytes{}).find("empty file"), std::string::npos);
}

TEST(ImageDecoding, OversizedHeadersAreRefusedBeforeDecoding) {
  for (const Bytes& b : {png_claiming(20000, 20000), jpeg_claiming(20000, 20000)}) {
    const auto start = std::chrono::steady_clock::now();
    const std::string e = decode_error(b);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_NE(e.find("20000x20000 pixels (400 megapixels) is over the limit of 200 megapixels"), std::string::npos)
        << e;
    EXPECT_LT(seconds, 0.5);  // nothing was decoded (or allocated and zeroed)
  }
  EXPECT_EQ(probe_image(png_claiming(20000, 20000)).width, 20000);
  // Under the limit, the same header fails as what it is: a file without the image data.
  const std::string short_data = decode_error(png_claiming(9000, 9000));
  EXPECT_NE(short_data.find("corrupt or unsupported PNG"), std::string::npos) << short_data;
  EXPECT_NE(decode_error(jpeg_claiming(9000, 9000)).find("JPEG"), std::string::npos);
  EXPECT_NO_THROW(check_pixel_count(20000, 10000, kMaxImagePixels));
  EXPECT_THROW(check_pixel_count(20000, 10001, kMaxImagePixels), Error);
  EXPECT_THROW(check_pixel_count(0, 10, kMaxImagePixels), Error);
}

// The library API: read_image_rgb and load_images name the file; skipping lists it.
TEST(ImageDecoding, BadFilesThroughTheLibrary) {
  const fs::path dir = fresh_dir("r3_bad_image_files");
  const Bytes jpeg = encode(".jpg", test_picture(320, 240)), png = encode(".png", test_picture(200, 150));
  Bytes corrupt = png;
  corrupt[corrupt.size() / 2] ^= 0x10;
  write_file(dir / "good.jpg", jpeg);
  write_file(dir / "truncated.jpg", Bytes(jpeg.begin(), jpeg.begin() + 5000));
  write_file(dir / "truncated.png", Bytes(png.begin(), png.begin() + std::ptrdiff_t(png.size() / 2)));
  write_file(dir / "corrupt.png", corrupt);
  write_file(dir / "huge.png", png_claiming(20000, 20000));
  { std::ofstream(dir / "text.jpg") << "not an image"; }
  { std::ofstream(dir / "notes.txt") << "camera: phone"; }
  const std::vector<std::pair<std::string, std::string>> bad = {{"truncated.jpg", "image file is truncated"},
                                                                {"truncated.png", "image file is truncated"},
                                                                {"corrupt.png", "CRC"},
                                                                {"huge.png", "megapixels"},
                                                                {"text.jpg", "not a JPEG"}};
  for (const auto& [name, why] : bad) {
    SCOPED_TRACE(name);
    const std::string path = (dir / name).string();
    try {
      read_image_rgb(path);
      ADD_FAILURE() << "no error";
    } catch (const BadImage& e) {
      EXPECT_EQ(e.path(), path);
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      EXPECT_NE(e.reason().find(why), std::string::npos) << e.reason();
    }
    EXPECT_THROW(load_images({(dir / "good.jpg").string(), path}, 224), BadImage);
  }
  // A folder: the text file is not listed as an image and is named once.
  std::vector<std::string> notes;
  const auto paths = resolve_image_inputs({dir.string()}, &notes);
  EXPECT_EQ(paths.size(), 6u);
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_NE(notes[0].find("notes.txt"), std::string::npos) << notes[0];
  EXPECT_NE(notes[0].find("1 file"), std::string::npos) << notes[0];
  // Skipping: the good image is loaded, every bad one listed with its reason.
  LoadImagesOptions options;
  options.size = 224;
  options.skip_bad_images = true;
  int calls = 0;
  options.on_image = [&] { ++calls; };
  const LoadedImages loaded = load_images(paths, options);
  EXPECT_EQ(calls, 6);
  ASSERT_EQ(loaded.images.size(), 1u);
  EXPECT_EQ(loaded.images[0].name, "good.jpg");
  ASSERT_EQ(loaded.skipped.size(), bad.size());
  for (const auto& sk : loaded.skipped) {
    bool found = false;
    for (const auto& [name, why] : bad) found |= sk.name == name && sk.reason.find(why) != std::string::npos;
    EXPECT_TRUE(found) << sk.name << ": " << sk.reason;
  }
  // Nothing usable: an error naming them.
  options.on_image = nullptr;
  try {
    load_images({(dir / "truncated.jpg").string(), (dir / "text.jpg").string()}, options);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("truncated.jpg"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("text.jpg"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

// Decoder warnings that do not spoil the pixels come back, prefixed with the file.
TEST(ImageDecoding, BenignWarningsAreVisible) {
  Bytes png = encode(".png", test_picture(16, 16));
  // An ancillary chunk with a bad CRC before IEND: libpng drops it with a warning.
  const Bytes chunk = {0, 0, 0, 1, 't', 'E', 'X', 't', 'x', 0, 0, 0, 0};
  png.insert(png.end() - 12, chunk.begin(), chunk.end());
  const fs::path dir = fresh_dir("r3_benign_warnings");
  write_file(dir / "a.png", png);
  std::vector<std::string> warnings;
  const cv::Mat rgb = read_image_rgb((dir / "a.png").string(), &warnings);
  EXPECT_TRUE(identical(rgb, opencv_rgb(encode(".png", test_picture(16, 16)))));
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("a.png: libpng: tEXt: CRC error"), std::string::npos) << warnings[0];
  fs::remove_all(dir);
}
