// Small image helpers shared by the modules.
#pragma once

#include <opencv2/core.hpp>

namespace lapose {

// Bilinear grey level of a CV_8U image at a sub-pixel position; the caller
// keeps (x, y) within [0, cols - 2] × [0, rows - 2].
inline float SampleGrey(const cv::Mat& grey, const cv::Point2d& q) {
  const int x0 = static_cast<int>(q.x), y0 = static_cast<int>(q.y);
  const float fx = static_cast<float>(q.x - x0), fy = static_cast<float>(q.y - y0);
  const uint8_t* r0 = grey.ptr<uint8_t>(y0);
  const uint8_t* r1 = grey.ptr<uint8_t>(y0 + 1);
  return (1 - fx) * (1 - fy) * r0[x0] + fx * (1 - fy) * r0[x0 + 1] + (1 - fx) * fy * r1[x0] + fx * fy * r1[x0 + 1];
}

// Bilinear sample of lut[grey] at q (same bounds as SampleGrey): the
// interpolation happens after the per-pixel mapping.
inline float SampleGreyLut(const cv::Mat& grey, const cv::Point2d& q, const float* lut) {
  const int x0 = static_cast<int>(q.x), y0 = static_cast<int>(q.y);
  const float fx = static_cast<float>(q.x - x0), fy = static_cast<float>(q.y - y0);
  const uint8_t* r0 = grey.ptr<uint8_t>(y0);
  const uint8_t* r1 = grey.ptr<uint8_t>(y0 + 1);
  return (1 - fx) * (1 - fy) * lut[r0[x0]] + fx * (1 - fy) * lut[r0[x0 + 1]] + (1 - fx) * fy * lut[r1[x0]] +
         fx * fy * lut[r1[x0 + 1]];
}

}  // namespace lapose
