#pragma once
// The points a reconstruction's exports write (points.ply, scene.glb,
// viewer.html, COLMAP's points3D), counted per image and then handed over one
// image at a time, so that no export holds more than one image's points: the
// same points in the same order as gather_point_cloud over the images' views
// (the max_points subsample included: random_subset_sorted over the total,
// walked alongside the images). The images are read only through
// pointmap_view, each released (release_pointmap_view) when done with.
#include <functional>
#include <span>
#include <vector>

#include "pipeline/geometry/point_cloud.h"
#include "pipeline/reconstruction.h"

namespace r3 {

struct ExportedPoints {
  PointCloudOptions options;
  std::vector<size_t> images;   // the images walked, in order
  std::vector<size_t> passing;  // per walked image: its pixels that pass min_conf with a finite point
  // With options.max_points below the passing total: the sorted indices (into
  // the passing points in walk order) of the kept ones; otherwise every point is kept.
  bool subsampled = false;
  std::vector<size_t> kept_subset;
  std::vector<size_t> kept;     // per walked image: its points kept
  size_t total = 0;             // points kept, all images
  PointBounds bounds;           // of the kept points
};

// The first pass (a second one for the bounds when subsampled). `images`:
// indices into rec.images, in the order the points are exported.
ExportedPoints count_exported_points(const Reconstruction& rec, std::vector<size_t> images,
                                     const PointCloudOptions& options);

// The k-th walked image's kept points, for each k in order: `points` has
// image_index k and pixel_index into that image; `first` is the index of
// points[0] among all kept points; `view` is the image's view (valid during the
// call only; rgb set when `with_colours`).
using ExportedImageVisitor =
    std::function<void(size_t k, size_t first, const PointCloud& points, const PointmapView& view)>;
void for_each_exported_image(const Reconstruction& rec, const ExportedPoints& points, bool with_colours,
                             const ExportedImageVisitor& visit);

// Of `points` (kept points first .. first + size - 1), those whose kept index
// is in `sorted_subset`, which is read from *cursor on (advanced past them).
PointCloud pick_points(const PointCloud& points, size_t first, std::span<const size_t> sorted_subset, size_t* cursor);

}  // namespace r3
