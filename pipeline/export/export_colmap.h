#pragma once
// COLMAP sparse model export (text and binary) and the images/ folder.
//
// Model built from the pipeline results (build_colmap_model):
// - one PINHOLE camera per image at processed resolution (camera_id = image_id),
//   params fx, fy, cx + 0.5, cy + 0.5: the pipeline puts pixel centres at
//   integers, COLMAP at +0.5, so the same projection needs the shift;
// - image_id = index + 1, qvec/tvec = cam_from_world, name = RegisteredImage::name;
// - every cloud point becomes a 3D point (point3D_id = index + 1) with a
//   one-observation track into the image it came from; that image gets a
//   POINTS2D entry at the pixel centre (x + 0.5, y + 0.5) referring back to it;
// - error = reprojection error of the point in its image, pixels.
// Writers write to the given directory (created if missing); making the
// output folder atomic is the caller's job.
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "pipeline/export/colmap_model.h"
#include "pipeline/geometry/camera.h"
#include "pipeline/geometry/point_cloud.h"

namespace r3 {

// `cloud.image_index` / `pixel_index` must refer to `images` (and the image
// sizes in `images[i].camera`). Throws r3::Error otherwise, or when a name
// is not COLMAP-safe (see colmap_safe_name).
ColmapModel build_colmap_model(std::span<const RegisteredImage> images, const PointCloud& cloud);

// cameras.txt, images.txt, points3D.txt
void write_colmap_text(const ColmapModel& model, const std::string& dir);
// cameras.bin, images.bin, points3D.bin
void write_colmap_binary(const ColmapModel& model, const std::string& dir);

// The model build_colmap_model builds, written as write_colmap_text and
// write_colmap_binary write it (the same bytes), without holding its points:
// one registered image after the other with that image's points (its
// pixel_index and colours; image_index is not read). `points_per_image[i]` is
// how many image i will bring (the files' headers need the totals first).
// Throws r3::Error naming the file that cannot be written, an image whose point
// count differs from the announced one, or an unsafe name.
class ColmapWriter {
 public:
  ColmapWriter(const std::string& dir, std::span<const RegisteredImage> images, std::span<const size_t> points_per_image);
  ~ColmapWriter();
  void add_image(const PointCloud& points);  // the next image's points, in order
  void close();

 private:
  struct Files;
  std::span<const RegisteredImage> images_;
  std::vector<size_t> points_per_image_;
  size_t next_image_ = 0, next_point_ = 0;
  std::unique_ptr<Files> files_;
};

// A name COLMAP's text format can hold: whitespace and path separators become '_'
// (COLMAP splits images.txt lines on spaces); empty becomes "image".
std::string colmap_safe_name(const std::string& name);

// Writes each view's rgb as `dir/<images[i].name>` (PNG when the name ends in .png;
// any extension cv::imwrite knows). Sizes come from views[i]. Throws r3::Error
// on a missing rgb, a size mismatch, an unsafe name, or a write failure.
void write_image_folder(const std::string& dir, std::span<const RegisteredImage> images,
                        std::span<const PointmapView> views);

}  // namespace r3
