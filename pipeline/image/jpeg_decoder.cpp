#include "pipeline/image/jpeg_decoder.h"

#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <string>
// clang-format off: jpeglib.h needs <cstdio> first
#include <jpeglib.h>
#include <jerror.h>
// clang-format on

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "pipeline/image/exif_orientation.h"

namespace r3 {
namespace {

// libjpeg's error manager, extended: errors and the warnings that mean the
// pixels are incomplete or damaged end the decode by a longjmp to the step
// that is running (see run_step); other warnings are collected.
struct StrictErrorManager {
  jpeg_error_mgr pub;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
  int code;  // libjpeg's code of what ended the decode
  std::vector<std::string>* warnings;
};

bool damages_pixels(int code) {
  switch (code) {
    case JWRN_JPEG_EOF:           // truncated: libjpeg pads with an EOI marker (grey rows)
    case JWRN_HIT_MARKER:         // premature end of data segment
    case JWRN_MUST_RESYNC:        // lost restart marker
    case JWRN_HUFF_BAD_CODE:
    case JWRN_ARITH_BAD_CODE:
    case JWRN_BOGUS_PROGRESSION:  // progressive scans that do not add up
    case JWRN_NOT_SEQUENTIAL:
      return true;
    default:
      return false;  // metadata warnings: JFIF version, Adobe transform, ICC, extraneous bytes
  }
}

[[noreturn]] void end_decode(j_common_ptr cinfo) {
  auto* err = reinterpret_cast<StrictErrorManager*>(cinfo->err);
  err->code = err->pub.msg_code;
  err->pub.format_message(cinfo, err->message);
  std::longjmp(err->jump, 1);
}

void on_message(j_common_ptr cinfo, int level) {
  if (level >= 0) return;  // trace messages
  auto* err = reinterpret_cast<StrictErrorManager*>(cinfo->err);
  if (damages_pixels(err->pub.msg_code)) end_decode(cinfo);
  err->pub.num_warnings++;
  if (err->warnings->size() < kMaxDecoderWarnings) {
    char text[JMSG_LENGTH_MAX];
    err->pub.format_message(cinfo, text);
    const std::string w = std::string("libjpeg: ") + text;
    for (const auto& seen : *err->warnings)
      if (seen == w) return;
    err->warnings->push_back(w);
  }
}

// One decompressor. Every libjpeg call runs inside a step function that has
// called setjmp and holds only trivially destructible locals, so the longjmp
// of an error skips no destructor; the step returns false and the message is
// in err.message.
struct JpegSession {
  jpeg_decompress_struct cinfo{};
  StrictErrorManager err{};
  explicit JpegSession(std::vector<std::string>* warnings) {
    cinfo.err = jpeg_std_error(&err.pub);
    err.pub.error_exit = end_decode;
    err.pub.emit_message = on_message;
    err.warnings = warnings;
  }
  ~JpegSession() { jpeg_destroy_decompress(&cinfo); }  // safe on a struct jpeg_create never filled
  JpegSession(const JpegSession&) = delete;
  JpegSession& operator=(const JpegSession&) = delete;
};

bool read_header(JpegSession& s, const uint8_t* data, size_t size) {
  if (setjmp(s.err.jump)) return false;
  jpeg_create_decompress(&s.cinfo);
  jpeg_mem_src(&s.cinfo, data, static_cast<unsigned long>(size));
  jpeg_save_markers(&s.cinfo, JPEG_APP0 + 1, 0xFFFF);  // EXIF
  jpeg_read_header(&s.cinfo, TRUE);
  return true;
}

// Decodes every row into `rows` (stride bytes apart, 3 bytes a pixel), or
// into one scratch row when `keep` is false (a decode that only validates).
bool read_pixels(JpegSession& s, J_COLOR_SPACE space, uint8_t* rows, size_t stride, bool keep) {
  if (setjmp(s.err.jump)) return false;
  s.cinfo.out_color_space = space;
  jpeg_start_decompress(&s.cinfo);
  if (keep && (s.cinfo.output_width != s.cinfo.image_width || s.cinfo.output_height != s.cinfo.image_height ||
               s.cinfo.output_components != 3)) {
    std::snprintf(s.err.message, sizeof s.err.message, "unexpected output layout");
    return false;
  }
  JSAMPARRAY scratch = keep ? nullptr
                            : (*s.cinfo.mem->alloc_sarray)(reinterpret_cast<j_common_ptr>(&s.cinfo), JPOOL_IMAGE,
                                                           s.cinfo.output_width * s.cinfo.output_components, 1);
  while (s.cinfo.output_scanline < s.cinfo.output_height) {
    JSAMPROW row = keep ? rows + size_t(s.cinfo.output_scanline) * stride : scratch[0];
    if (jpeg_read_scanlines(&s.cinfo, &row, 1) != 1) {
      std::snprintf(s.err.message, sizeof s.err.message, "the decoder stopped at row %u",
                    s.cinfo.output_scanline);
      return false;
    }
  }
  jpeg_finish_decompress(&s.cinfo);
  return true;
}

[[noreturn]] void fail(const JpegSession& s) {
  if (s.err.code == JWRN_JPEG_EOF) throw Error(std::string("image file is truncated (libjpeg: ") + s.err.message + ")");
  throw Error(std::string("corrupt or unsupported JPEG (libjpeg: ") + s.err.message + ")");
}

int orientation_of(const jpeg_decompress_struct& cinfo) {
  for (jpeg_saved_marker_ptr m = cinfo.marker_list; m; m = m->next)
    if (m->marker == JPEG_APP0 + 1 && m->data_length >= 6 && std::memcmp(m->data, "Exif\0\0", 6) == 0)
      return exif_orientation({m->data + 6, m->data_length - 6});
  return 1;
}

}  // namespace

DecodedImage decode_jpeg(std::span<const uint8_t> bytes, int64_t max_pixels) {
  DecodedImage out;
  JpegSession s(&out.warnings);
  if (!read_header(s, bytes.data(), bytes.size())) fail(s);
  check_pixel_count(s.cinfo.image_width, s.cinfo.image_height, max_pixels);
  const int orientation = orientation_of(s.cinfo);
  if (s.cinfo.num_components == 4) {
    // CMYK and YCCK: checked here like the others, the pixels from OpenCV
    // (its CMYK conversion, unchanged from before).
    if (!read_pixels(s, JCS_CMYK, nullptr, 0, /*keep=*/false)) fail(s);
    cv::Mat bgr;
    try {
      bgr = cv::imdecode(cv::Mat(1, int(bytes.size()), CV_8UC1, const_cast<uint8_t*>(bytes.data())), cv::IMREAD_COLOR);
    } catch (const cv::Exception& e) {
      throw Error(std::string("cannot decode the CMYK JPEG: ") + e.what());
    }
    if (bgr.empty() || bgr.type() != CV_8UC3) throw Error("cannot decode the CMYK JPEG");
    cv::cvtColor(bgr, out.rgb, cv::COLOR_BGR2RGB);  // imdecode applied the orientation
    return out;
  }
  cv::Mat rgb(int(s.cinfo.image_height), int(s.cinfo.image_width), CV_8UC3);
  if (!read_pixels(s, JCS_RGB, rgb.data, rgb.step, /*keep=*/true)) fail(s);
  out.rgb = apply_exif_orientation(rgb, orientation);
  return out;
}

}  // namespace r3
