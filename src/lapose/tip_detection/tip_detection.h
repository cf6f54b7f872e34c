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
// That first answer sits 1-1.5 px behind the near rim (toward the handle), for
// two reasons the rim fit then removes. (1) The rim is an ellipse's near arc:
// on the midline it reaches farthest toward the tip, off the midline it curves
// back toward the handle, so a median across the band flips where the arc is
// at a quarter of the band, not on the midline. (2) Blur (lens, motion) mixes
// light linearly but the video is gamma-encoded, which moves the steepest grey
// step of a blurred edge toward its dark side. The fit linearises the grey
// levels (gamma), finds the step in each column across the band on its own,
// and fits the arc t(o) = t_mid - c (1 - sqrt(1 - (o/w)^2)) + e o through the
// columns' steps (o across, w the half-width; robust weights): the junction
// is t_mid, the arc on the midline, i.e. the near rim point the pose module
// expects.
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
  // Refine the junction by the rim fit above (false: the median profile's step).
  bool rim_fit = true;
  // The video's encoding gamma: grey g is light (g/255)^gamma for the rim fit
  // (2.2: sRGB / BT.709 video; 1: fit the grey levels as they are), as edges.refine_gamma.
  double rim_gamma = 2.2;
  // Half-length of the rim fit's step boxes (px): short, since a column's step
  // is sharp, long enough to average the sensor's noise.
  double rim_step_half_px = 1.5;
  // A fit needs at least this many columns with a clear step; with fewer, or
  // when the fit lands farther than max(3 px, 0.3 half-widths) from the first
  // answer, the first answer stands.
  int rim_min_columns = 6;
  void Check() const;
};

struct TipDetectionResult {
  bool ok = false;
  std::string reason;
  cv::Point2d junction_px;
  double contrast = 0;  // grey-level rise at the junction
  bool rim_fitted = false;  // junction_px is the rim fit's (else the median profile's step)
};

class TipDetector {
 public:
  explicit TipDetector(const TipDetectionOptions& options);
  TipDetectionResult Process(const cv::Mat& grey, const ImageSegment& left, const ImageSegment& right) const;

 private:
  // The rim fit about station t0 (px along u from mt); false if it does not hold.
  bool FitRim(const cv::Mat& grey, const cv::Point2d& mt, const cv::Point2d& u, double t0, double half_width_px,
              double* t_mid) const;

  TipDetectionOptions o_;
  float lut_[256];  // grey level -> linear light, by o_.rim_gamma
};

}  // namespace lapose
