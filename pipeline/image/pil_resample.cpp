#include "pipeline/image/pil_resample.h"

#include <cmath>
#include <cstdint>
#include <opencv2/core/utility.hpp>
#include <string>
#include <vector>

#include "core/error.h"

namespace r3 {
namespace {

constexpr int kPrecisionBits = 32 - 8 - 2;  // 8 bits of value, 2 of headroom for negative lobes

double bicubic_kernel(double x) {
  constexpr double a = -0.5;
  x = std::fabs(x);
  if (x < 1.0) return ((a + 2.0) * x - (a + 3.0)) * x * x + 1.0;
  if (x < 2.0) return (((x - 5.0) * x + 8.0) * x - 4.0) * a;
  return 0.0;
}

double sinc(double x) {
  if (x == 0.0) return 1.0;
  x *= M_PI;
  return std::sin(x) / x;
}

double lanczos_kernel(double x) {
  if (-3.0 <= x && x < 3.0) return sinc(x) * sinc(x / 3.0);
  return 0.0;
}

// Fixed-point taps of one axis: output o reads `count[o]` inputs from `first[o]`.
struct AxisTaps {
  int ksize = 0;
  std::vector<int> first, count;
  std::vector<int32_t> weights;  // [out][ksize]
};

AxisTaps make_taps(int in_size, int out_size, ResampleFilter filter) {
  const double support_base = filter == ResampleFilter::Bicubic ? 2.0 : 3.0;
  const double scale = static_cast<double>(in_size) / out_size;
  const double filter_scale = scale < 1.0 ? 1.0 : scale;  // widen the kernel only when shrinking
  const double support = support_base * filter_scale;
  AxisTaps t;
  t.ksize = static_cast<int>(std::ceil(support)) * 2 + 1;
  t.first.resize(out_size);
  t.count.resize(out_size);
  t.weights.assign(static_cast<size_t>(out_size) * t.ksize, 0);
  std::vector<double> k(t.ksize);
  for (int o = 0; o < out_size; ++o) {
    const double center = (o + 0.5) * scale;
    // Truncation toward zero after +0.5, as PIL does (it is not floor for negatives).
    int lo = static_cast<int>(center - support + 0.5);
    if (lo < 0) lo = 0;
    int hi = static_cast<int>(center + support + 0.5);
    if (hi > in_size) hi = in_size;
    const int n = hi - lo;
    double sum = 0.0;
    for (int i = 0; i < n; ++i) {
      const double x = (i + lo - center + 0.5) / filter_scale;
      k[i] = filter == ResampleFilter::Bicubic ? bicubic_kernel(x) : lanczos_kernel(x);
      sum += k[i];
    }
    int32_t* w = &t.weights[static_cast<size_t>(o) * t.ksize];
    for (int i = 0; i < n; ++i) {
      const double v = sum != 0.0 ? k[i] / sum : k[i];
      // Round half away from zero into 22 fractional bits.
      const double s = v * static_cast<double>(1 << kPrecisionBits);
      w[i] = static_cast<int32_t>(v < 0 ? s - 0.5 : s + 0.5);
    }
    t.first[o] = lo;
    t.count[o] = n;
  }
  return t;
}

inline uint8_t clip8(int64_t acc) {
  const int64_t v = acc >> kPrecisionBits;  // arithmetic shift, like PIL's table lookup
  return static_cast<uint8_t>(v < 0 ? 0 : (v > 255 ? 255 : v));
}

// dst row y reads src row (y + row_offset).
// Rows are independent, so splitting them over threads leaves the result unchanged.
void resample_horizontal(const cv::Mat& src, cv::Mat& dst, int row_offset, const AxisTaps& t) {
  const int cn = src.channels();
  cv::parallel_for_(cv::Range(0, dst.rows), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y) {
      const uint8_t* in = src.ptr<uint8_t>(y + row_offset);
      uint8_t* out = dst.ptr<uint8_t>(y);
      for (int x = 0; x < dst.cols; ++x) {
        const int32_t* w = &t.weights[static_cast<size_t>(x) * t.ksize];
        const uint8_t* p = in + static_cast<size_t>(t.first[x]) * cn;
        for (int c = 0; c < cn; ++c) {
          int64_t acc = 1 << (kPrecisionBits - 1);
          for (int i = 0; i < t.count[x]; ++i) acc += static_cast<int64_t>(p[i * cn + c]) * w[i];
          out[x * cn + c] = clip8(acc);
        }
      }
    }
  });
}

// first_shift is subtracted from every tap start (the intermediate starts at that source row).
void resample_vertical(const cv::Mat& src, cv::Mat& dst, int first_shift, const AxisTaps& t) {
  const int row_len = src.cols * src.channels();
  cv::parallel_for_(cv::Range(0, dst.rows), [&](const cv::Range& rows) {
    std::vector<int64_t> acc(row_len);
    for (int y = rows.start; y < rows.end; ++y) {
      const int32_t* w = &t.weights[static_cast<size_t>(y) * t.ksize];
      std::fill(acc.begin(), acc.end(), int64_t{1} << (kPrecisionBits - 1));
      for (int i = 0; i < t.count[y]; ++i) {
        const uint8_t* in = src.ptr<uint8_t>(t.first[y] - first_shift + i);
        const int64_t wi = w[i];
        for (int j = 0; j < row_len; ++j) acc[j] += in[j] * wi;
      }
      uint8_t* out = dst.ptr<uint8_t>(y);
      for (int j = 0; j < row_len; ++j) out[j] = clip8(acc[j]);
    }
  });
}

}  // namespace

cv::Mat pil_resize(const cv::Mat& src, int out_w, int out_h, ResampleFilter filter) {
  if (src.empty()) throw Error("pil_resize: empty input image");
  if (src.depth() != CV_8U || src.channels() < 1 || src.channels() > 4)
    throw Error("pil_resize: expected an 8-bit image with 1-4 channels, got type " + std::to_string(src.type()));
  if (out_w <= 0 || out_h <= 0)
    throw Error("pil_resize: invalid output size " + std::to_string(out_w) + "x" + std::to_string(out_h));
  const bool need_h = out_w != src.cols;
  const bool need_v = out_h != src.rows;
  if (!need_h && !need_v) return src.clone();

  const AxisTaps vt = make_taps(src.rows, out_h, filter);
  cv::Mat cur = src;
  int shift = 0;
  if (need_h) {
    // Only the rows the vertical pass will read are resampled horizontally.
    const int row_first = vt.first.front();
    const int row_last = vt.first.back() + vt.count.back();
    const AxisTaps ht = make_taps(src.cols, out_w, filter);
    cv::Mat tmp(row_last - row_first, out_w, src.type());
    resample_horizontal(src, tmp, row_first, ht);
    cur = tmp;
    shift = row_first;
  }
  if (!need_v) return need_h ? cur : src.clone();
  cv::Mat out(out_h, cur.cols, src.type());
  resample_vertical(cur, out, shift, vt);
  return out;
}

}  // namespace r3
