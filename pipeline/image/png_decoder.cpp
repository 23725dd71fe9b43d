#include "pipeline/image/png_decoder.h"

#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <png.h>

#include "core/error.h"
#include "pipeline/image/exif_orientation.h"

namespace r3 {
namespace {

// libpng reads through this: the bytes, and what ended the decode.
struct PngSource {
  std::span<const uint8_t> bytes;
  size_t at = 0;
  bool truncated = false;
  char message[256] = {};
  std::vector<std::string>* warnings = nullptr;
};

void read_bytes(png_structp png, png_bytep out, size_t n) {
  auto* src = static_cast<PngSource*>(png_get_io_ptr(png));
  if (n > src->bytes.size() - src->at) {
    src->truncated = true;
    png_error(png, "the file ends early");
  }
  std::memcpy(out, src->bytes.data() + src->at, n);
  src->at += n;
}

// libpng's error callback must not return; the longjmp lands in the running step.
[[noreturn]] void on_error(png_structp png, png_const_charp message) {
  auto* src = static_cast<PngSource*>(png_get_error_ptr(png));
  std::snprintf(src->message, sizeof src->message, "%s", message);
  png_longjmp(png, 1);
}

void on_warning(png_structp png, png_const_charp message) {
  auto* src = static_cast<PngSource*>(png_get_error_ptr(png));
  if (src->warnings->size() >= kMaxDecoderWarnings) return;
  const std::string w = std::string("libpng: ") + message;
  for (const auto& seen : *src->warnings)
    if (seen == w) return;
  src->warnings->push_back(w);
}

// One reader. Every libpng call runs inside a step function that has called
// setjmp and holds only trivially destructible locals, so the longjmp of an
// error skips no destructor; the step returns false, the message is in source.
struct PngSession {
  PngSource source;
  png_structp png = nullptr;
  png_infop info = nullptr;
  ~PngSession() { png_destroy_read_struct(&png, info ? &info : nullptr, nullptr); }
};

struct PngLayout {
  png_uint_32 width = 0, height = 0;
  int bit_depth = 0, color_type = 0;
};

bool read_info(PngSession& s, PngLayout& layout) {
  if (setjmp(png_jmpbuf(s.png))) return false;
  png_set_read_fn(s.png, &s.source, read_bytes);
  png_read_info(s.png, s.info);
  png_get_IHDR(s.png, s.info, &layout.width, &layout.height, &layout.bit_depth, &layout.color_type, nullptr, nullptr,
               nullptr);
  return true;
}

// The transformations of OpenCV's IMREAD_COLOR in RGB order, then every row
// (`rows` holds one pointer per row) and the chunks after the image data.
bool read_pixels(PngSession& s, const PngLayout& layout, png_bytep* rows) {
  if (setjmp(png_jmpbuf(s.png))) return false;
  if (layout.bit_depth == 16) png_set_strip_16(s.png);
  png_set_strip_alpha(s.png);
  if (layout.color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(s.png);
  const bool gray = (layout.color_type & PNG_COLOR_MASK_COLOR) == 0;
  if (gray && layout.bit_depth < 8) png_set_expand_gray_1_2_4_to_8(s.png);
  if (gray) png_set_gray_to_rgb(s.png);
  png_set_interlace_handling(s.png);
  png_read_update_info(s.png, s.info);
  if (png_get_rowbytes(s.png, s.info) != size_t(layout.width) * 3 || png_get_channels(s.png, s.info) != 3) {
    std::snprintf(s.source.message, sizeof s.source.message, "unexpected row layout");
    return false;
  }
  png_read_image(s.png, rows);
  png_read_end(s.png, s.info);
  return true;
}

[[noreturn]] void fail(const PngSession& s) {
  if (s.source.truncated) throw Error("image file is truncated (" + std::string(s.source.message) + ")");
  throw Error("corrupt or unsupported PNG (libpng: " + std::string(s.source.message) + ")");
}

}  // namespace

DecodedImage decode_png(std::span<const uint8_t> bytes, int64_t max_pixels) {
  DecodedImage out;
  PngSession s;
  s.source.bytes = bytes;
  s.source.warnings = &out.warnings;
  s.png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &s.source, on_error, on_warning);
  if (!s.png) throw Error("libpng could not start");
  s.info = png_create_info_struct(s.png);
  if (!s.info) throw Error("libpng could not start");
  PngLayout layout;
  if (!read_info(s, layout)) fail(s);
  check_pixel_count(layout.width, layout.height, max_pixels);
  cv::Mat rgb(int(layout.height), int(layout.width), CV_8UC3);
  std::vector<png_bytep> rows(layout.height);
  for (png_uint_32 y = 0; y < layout.height; ++y) rows[y] = rgb.ptr<uint8_t>(int(y));
  if (!read_pixels(s, layout, rows.data())) fail(s);
  int orientation = 1;
  png_uint_32 exif_size = 0;
  png_bytep exif = nullptr;
  if (png_get_valid(s.png, s.info, PNG_INFO_eXIf) && png_get_eXIf_1(s.png, s.info, &exif_size, &exif) && exif)
    orientation = exif_orientation({exif, exif_size});
  out.rgb = apply_exif_orientation(rgb, orientation);
  return out;
}

}  // namespace r3
