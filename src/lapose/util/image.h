// Small image helpers shared by the modules.
#pragma once

#include <cmath>
#include <opencv2/core.hpp>

namespace lapose {

// lut[g] = 255 (g / 255)^gamma: a gamma-encoded grey level as linear light.
// Optics and motion blur act on light, so a blurred step is symmetric (its
// steepest point on the true outline) only in linear values.
inline void LinearLightLut(double gamma, float lut[256]) {
  for (int g = 0; g < 256; ++g) lut[g] = static_cast<float>(255.0 * std::pow(g / 255.0, gamma));
}

// Sub-pixel offset (in samples, within ±0.5) of the peak of a parabola
// through a sampled maximum `peak` and its neighbours; 0 where they are flat.
inline double ParabolaPeakOffset(double prev, double peak, double next) {
  const double den = prev - 2 * peak + next;
  return den < 0 ? 0.5 * (prev - next) / den : 0.0;
}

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
