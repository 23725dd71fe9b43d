#pragma once
// Image discovery and decoding for the reconstruction inputs. Decoding follows
// the official `load_images`: EXIF orientation applied (PIL.ImageOps.exif_transpose),
// alpha dropped without compositing, gray replicated to RGB (`.convert('RGB')`),
// and, like PIL, a truncated or corrupt file is an error rather than a grey picture.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/image/bad_image.h"
#include "pipeline/image/decoded_image.h"
#include "pipeline/image/image_probe.h"

namespace r3 {

// True when the file name ends (case-insensitively) in an accepted extension:
// .jpg .jpeg .png as the official code, plus .webp .bmp .tif .tiff (decoded by OpenCV).
bool is_supported_image_name(const std::string& name);

// The supported images of `folder` (regular files, non-recursive) as full paths,
// sorted by file name in code-point order like Python's sorted(os.listdir()).
// Other files are skipped; `not_images`, if given, receives their names (sorted).
// Throws r3::Error if the folder is missing or holds no image.
std::vector<std::string> list_images(const std::string& folder, std::vector<std::string>* not_images = nullptr);

// Expands command-line style inputs: each entry is a folder (its list_images())
// or an image file (kept in the given order). Throws r3::Error naming a missing
// path or a file with an unsupported extension, or when nothing is left.
// `notes`, if given, receives one line per folder that held files that are not
// images, naming them.
std::vector<std::string> resolve_image_inputs(const std::vector<std::string>& inputs,
                                              std::vector<std::string>* notes = nullptr);

// Decodes an image file's bytes: the format from its signature (not the
// name), the size from its header, refused over `max_pixels` before any
// decoding; JPEG through libjpeg-turbo and PNG through libpng, strictly
// (jpeg_decoder.h, png_decoder.h), WebP, BMP and TIFF through OpenCV.
// Throws r3::Error with the reason (no file name).
DecodedImage decode_image(std::span<const uint8_t> bytes, int64_t max_pixels = kMaxImagePixels);

// Decodes `path` to CV_8UC3 in RGB order (H x W x 3, row-major), with the EXIF
// orientation applied. Throws BadImage naming the file if it is missing,
// unreadable, not an image, truncated, corrupt or over `max_pixels`. The
// decoder's non-fatal warnings go to `warnings` (prefixed with the path) if given.
cv::Mat read_image_rgb(const std::string& path, std::vector<std::string>* warnings = nullptr,
                       int64_t max_pixels = kMaxImagePixels);

}  // namespace r3
