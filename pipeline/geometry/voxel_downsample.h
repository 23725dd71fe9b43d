#pragma once
// Voxel-grid downsampling of a point cloud: one point per occupied cubic voxel
// (the centroid of the points that fall in it), so that a dense cloud of tens
// of millions of points becomes a surface sampled at about one point per voxel
// before nearest-neighbour metrics. Voxels are aligned to the origin
// (voxel k along an axis spans [k*size, (k+1)*size)); the output is in
// ascending voxel order, hence deterministic.
#include <span>
#include <vector>

#include <Eigen/Core>

namespace r3 {

// Throws r3::Error when `voxel_size` is not positive and finite, a point is
// not finite, or the cloud spans more than 2^21 voxels along an axis (the
// voxel key packs 21 bits per axis; a larger voxel is needed then).
std::vector<Eigen::Vector3f> voxel_downsample(std::span<const Eigen::Vector3f> points, double voxel_size);

}  // namespace r3
