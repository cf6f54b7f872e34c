// Module 4 of the reference paper (Sec. III-B4): the junction pixel X_M-Tip
// where the dark shaft meets the metallic head, along the midline between the
// two edge lines.
//
// The midline is sampled every 0.25 px from the shaft toward the tip and past
// it. At each station the profile takes the median of grey levels across the
// central part of the shaft's width: the median ignores the specular stripe
// that the scope's light paints along the shaft and isolated highlights. The
// junction is the strongest dark-to-bright step of that profile (a box-filter
// step detector), located to sub-pixel precision by a parabola through its
// peak. A step weaker than min_contrast means no junction.
//
// Thread-compatible; single-threaded.
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "lapose/pose_estimation/pose_estimation.h"

namespace lapose {

struct TipDetectionOptions {
  // Search from this far behind the edges' tip end (px, toward the handle) ...
  double search_behind_px = 40.0;
  // ... to this far beyond it (px, toward the jaws).
  double search_ahead_px = 40.0;
  // Fraction of the shaft's width sampled across the midline.
  double band_fraction = 0.6;
  // Half-length of the step detector's boxes (px).
  double step_half_px = 3.0;
  // Smallest grey-level rise that counts as the junction.
  double min_contrast = 12.0;
  void Check() const;
};

struct TipDetectionResult {
  bool ok = false;
  std::string reason;
  cv::Point2d junction_px;
  double contrast = 0;  // grey-level rise at the junction
};

class TipDetector {
 public:
  explicit TipDetector(const TipDetectionOptions& options);
  TipDetectionResult Process(const cv::Mat& grey, const ImageSegment& left, const ImageSegment& right) const;

 private:
  TipDetectionOptions o_;
};

}  // namespace lapose
