// libFuzzer entry for the image loader: the bytes are an image file, decoded
// as read_image_rgb does (header probe, size limit, strict JPEG and PNG
// decoders, OpenCV for WebP, BMP and TIFF, EXIF orientation), then the
// official resize-and-crop plan is made for its size in both modes (the
// resampling itself is input-independent arithmetic, tested against a
// reference in test_preprocess, and would cost ~100 ms an input). Any outcome other than success or r3::Error (a crash, a sanitizer
// report, another exception, a timeout, an allocation over -rss_limit_mb) is
// a finding.
//   fuzz_image -max_total_time=60 -rss_limit_mb=2048 CORPUS_DIR fuzz/seeds/image
#include <cstddef>
#include <cstdint>
#include <span>

#include "core/error.h"
#include "pipeline/image/exif_orientation.h"
#include "pipeline/image/image_io.h"
#include "pipeline/image/image_probe.h"
#include "pipeline/image/preprocess.h"

namespace {

// Smaller than the loader's 200 megapixels so that a header claiming a large
// image costs milliseconds, not seconds; the limit's code path is the same.
constexpr int64_t kFuzzMaxPixels = 4096 * 4096;

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::span<const uint8_t> bytes(data, size);
  r3::exif_orientation(bytes);  // the EXIF parser on its own, on any bytes
  try {
    r3::probe_image(bytes);
  } catch (const r3::Error&) {
  }
  try {
    const r3::DecodedImage d = r3::decode_image(bytes, kFuzzMaxPixels);
    if (d.rgb.type() != CV_8UC3 || d.rgb.empty()) __builtin_trap();  // decoders promise RGB or an error
    for (int size : {224, 512}) {
      try {
        r3::plan_resize_crop(d.rgb.cols, d.rgb.rows, size);
      } catch (const r3::Error&) {  // too small or too elongated to crop: refused by name
      }
    }
  } catch (const r3::Error&) {
  }
  return 0;
}
