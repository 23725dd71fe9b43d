// libFuzzer entry for the image loader: the bytes are an image file, decoded
// as read_image_rgb does (header probe, size limit, strict JPEG and PNG
// decoders, OpenCV for WebP, BMP and TIFF, EXIF orientation), then
// preprocessed as load_images does when the picture is small enough to be
// quick. Any outcome other than success or r3::Error (a crash, a sanitizer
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
constexpr int64_t kPreprocessMaxPixels = 512 * 512;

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
    if (int64_t(d.rgb.total()) <= kPreprocessMaxPixels) {
      r3::preprocess_image(d.rgb, 224);
      r3::preprocess_image(d.rgb, 512, /*square_ok=*/false, 64, 48);
    }
  } catch (const r3::Error&) {
  }
  return 0;
}
