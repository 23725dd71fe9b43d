#pragma once
// Image discovery and decoding for the reconstruction inputs. Decoding follows
// the official `load_images`: EXIF orientation applied (PIL.ImageOps.exif_transpose),
// alpha dropped without compositing, gray replicated to RGB (`.convert('RGB')`).
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace r3 {

// True when the file name ends (case-insensitively) in an accepted extension:
// .jpg .jpeg .png as the official code, plus .webp .bmp .tif .tiff (decoded by OpenCV).
bool is_supported_image_name(const std::string& name);

// The supported images of `folder` (regular files, non-recursive) as full paths,
// sorted by file name in code-point order like Python's sorted(os.listdir()).
// Other files are skipped. Throws r3::Error if the folder is missing or holds no image.
std::vector<std::string> list_images(const std::string& folder);

// Expands command-line style inputs: each entry is a folder (its list_images())
// or an image file (kept in the given order). Throws r3::Error naming a missing
// path or a file with an unsupported extension, or when nothing is left.
std::vector<std::string> resolve_image_inputs(const std::vector<std::string>& inputs);

// Decodes `path` to CV_8UC3 in RGB order (H x W x 3, row-major), with the EXIF
// orientation applied. Throws r3::Error naming the file if it is missing,
// unreadable or corrupt.
cv::Mat read_image_rgb(const std::string& path);

}  // namespace r3
