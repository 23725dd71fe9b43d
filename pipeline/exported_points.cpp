#include "pipeline/exported_points.h"

#include "core/error.h"

namespace r3 {
namespace {

// Image i's passing points, exactly as gather_point_cloud selects them (it is
// called on the one view), with the view they came from.
template <class Visit>
void visit_passing(const Reconstruction& rec, size_t i, bool with_colours, const PointCloudOptions& options,
                   const Visit& visit) {
  const PointmapView view = pointmap_view(rec, i, with_colours);
  PointCloudOptions all = options;
  all.max_points = 0;
  PointCloud points;
  try {
    points = gather_point_cloud(std::span(&view, 1), all);
  } catch (const Error& e) {
    throw Error("image " + rec.images[i].name + ": " + e.what());
  }
  visit(points, view);
  release_pointmap_view(rec, i);
}

PointCloud select(const PointCloud& points, const std::vector<char>& keep) {
  PointCloud out;
  for (size_t p = 0; p < points.size(); ++p) {
    if (!keep[p]) continue;
    out.xyz.push_back(points.xyz[p]);
    out.rgb.push_back(points.rgb[p]);
    out.conf.push_back(points.conf[p]);
    out.image_index.push_back(points.image_index[p]);
    out.pixel_index.push_back(points.pixel_index[p]);
  }
  return out;
}

// The walk itself: for each image its passing points reduced to the kept ones.
template <class Visit>
void walk(const Reconstruction& rec, const ExportedPoints& e, bool with_colours, const Visit& visit) {
  size_t passing_before = 0, kept_before = 0, cursor = 0;
  for (size_t k = 0; k < e.images.size(); ++k) {
    visit_passing(rec, e.images[k], with_colours, e.options, [&](PointCloud& points, const PointmapView& view) {
      if (points.size() != e.passing[k])
        throw Error("image " + rec.images[e.images[k]].name + " changed during the export (" +
                    std::to_string(points.size()) + " points, counted " + std::to_string(e.passing[k]) + ")");
      for (auto& v : points.image_index) v = int32_t(k);
      if (e.subsampled) {
        std::vector<char> keep(points.size(), 0);
        for (; cursor < e.kept_subset.size() && e.kept_subset[cursor] < passing_before + points.size(); ++cursor)
          keep[e.kept_subset[cursor] - passing_before] = 1;
        points = select(points, keep);
      }
      visit(k, kept_before, points, view);
      passing_before += e.passing[k];
      kept_before += points.size();
    });
  }
}

}  // namespace

ExportedPoints count_exported_points(const Reconstruction& rec, std::vector<size_t> images,
                                     const PointCloudOptions& options) {
  ExportedPoints e;
  e.options = options;
  e.images = std::move(images);
  size_t passing = 0;
  for (size_t i : e.images)
    visit_passing(rec, i, /*with_colours=*/false, options, [&](const PointCloud& points, const PointmapView&) {
      e.passing.push_back(points.size());
      passing += points.size();
      for (const auto& p : points.xyz) e.bounds.add(p);
    });
  e.subsampled = options.max_points > 0 && passing > options.max_points;
  if (!e.subsampled) {
    e.kept = e.passing;
    e.total = passing;
    return e;
  }
  e.kept_subset = random_subset_sorted(passing, options.max_points, options.seed);
  e.total = e.kept_subset.size();
  e.bounds = PointBounds{};
  walk(rec, e, /*with_colours=*/false, [&](size_t, size_t, const PointCloud& points, const PointmapView&) {
    e.kept.push_back(points.size());
    for (const auto& p : points.xyz) e.bounds.add(p);
  });
  return e;
}

void for_each_exported_image(const Reconstruction& rec, const ExportedPoints& points, bool with_colours,
                             const ExportedImageVisitor& visit) {
  walk(rec, points, with_colours, visit);
}

PointCloud pick_points(const PointCloud& points, size_t first, std::span<const size_t> sorted_subset, size_t* cursor) {
  std::vector<char> keep(points.size(), 0);
  for (; *cursor < sorted_subset.size() && sorted_subset[*cursor] < first + points.size(); ++*cursor) {
    if (sorted_subset[*cursor] < first) throw Error("pick_points: the subset is not sorted or was skipped");
    keep[sorted_subset[*cursor] - first] = 1;
  }
  return select(points, keep);
}

}  // namespace r3
