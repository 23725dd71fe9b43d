#pragma once
// The official "normdist" image affinity (regist3r/inference.py
// get_affinity_matrix): each image's encoder tokens are
// mean-pooled over 4 quadrants of the token grid, concatenated and L2-normalised;
// the affinity is the matrix of dot products.
#include <functional>
#include <span>
#include <vector>

#include <Eigen/Core>

namespace r3 {

// Descriptor of one image from its encoder output `tokens` [h*w, C] (row-major
// token grid, channel fastest): the means over the quadrants split at h/2, w/2
// (top/left halves get the floor) in the order TL, TR, BL, BR, concatenated to
// 4C and divided by max(||x||, 1e-12). Accumulated in double.
// Deviation: with h or w = 1 a quadrant is empty; the official mean would be NaN,
// here that quadrant contributes zeros.
Eigen::VectorXd normdist_descriptor(const float* tokens, int h, int w, int channels);

// A[a][b] = <f_a, f_b> for the descriptors of every image. `features[i]` holds
// h*w*channels floats. Symmetric, diagonal ~1 (not forced). Throws r3::Error on
// a size mismatch or an empty list.
Eigen::MatrixXd normdist_affinity(const std::vector<std::vector<float>>& features, int h, int w, int channels);

// The same from each image's descriptor, asked for one image at a time (so the
// features need not all be in memory at once).
Eigen::MatrixXd normdist_affinity(size_t images, const std::function<Eigen::VectorXd(size_t)>& descriptor_of);

// normdist_descriptor of image `image`'s tokens, which must hold h*w*channels
// values (r3::Error naming the image otherwise).
Eigen::VectorXd normdist_descriptor_checked(std::span<const float> tokens, int h, int w, int channels, size_t image);

}  // namespace r3
