// Small image helpers shared by the modules.
#pragma once

#include <opencv2/core.hpp>

namespace lapose {

// Bilinear sample of map(grey) of a CV_8U image at a sub-pixel position q
// (the mapping applied to each of the four pixels before interpolating); the
// caller keeps q within [0, cols - 2] × [0, rows - 2].
template <class Map>
inline float SampleGreyMapped(const cv::Mat& grey, const cv::Point2d& q, Map map) {
  const int x0 = static_cast<int>(q.x), y0 = static_cast<int>(q.y);
  const float fx = static_cast<float>(q.x - x0), fy = static_cast<float>(q.y - y0);
  const uint8_t* r0 = grey.ptr<uint8_t>(y0);
  const uint8_t* r1 = grey.ptr<uint8_t>(y0 + 1);
  return (1 - fx) * (1 - fy) * map(r0[x0]) + fx * (1 - fy) * map(r0[x0 + 1]) + (1 - fx) * fy * map(r1[x0]) +
         fx * fy * map(r1[x0 + 1]);
}

// Bilinear grey level at q.
inline float SampleGrey(const cv::Mat& grey, const cv::Point2d& q) {
  return SampleGreyMapped(grey, q, [](uint8_t v) { return static_cast<float>(v); });
}

// Bilinear sample of lut[grey] at q.
inline float SampleGreyLut(const cv::Mat& grey, const cv::Point2d& q, const float* lut) {
  return SampleGreyMapped(grey, q, [lut](uint8_t v) { return lut[v]; });
}

}  // namespace lapose
