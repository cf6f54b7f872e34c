// Zero-phase smoothing of a recording's depth along each pose's camera ray.
//
// Beyond the paper. The tip's image position is measured to about a pixel;
// its distance from the camera comes from the edge pair's width, to about
// 1.5 mm, and the errors of neighbouring frames are only partly correlated
// (0.3-0.45 at 10 fps on the unseen-scope sets). A recording can average that
// distance over a short window centred on each frame: the point moves along
// its own ray, so its image position (and every X/Y the image fixes) stays,
// and a symmetric window leaves no lag on steady motion. Live output cannot
// see the frames after it, so this is for offline runs (`lapose track
// --smooth-depth-s`, `lapose eval --smooth-depth-s`). Measured:
// models/README.md, "Recordings".
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <vector>

namespace lapose {

struct DepthSmoothingOptions {
  // Half the averaging window (s): a pose's distance from the camera centre
  // becomes the mean over it and the measured poses within ± this of it,
  // the same number on each side (the shorter side's count), so the window
  // stays centred in time. A side ends at the window's edge, at a frame
  // without a measured pose, or at a jump (below). 0: off.
  double half_window_s = 0.0;
  // A neighbour whose tip lies farther than this from the next one inward
  // (mm) ends the window on its side: a cut in the video. Not lower: a
  // frame whose edge search went 5-20 mm wrong gains more from its
  // neighbours than it costs them (whole-run incision, 0.1 s, learned
  // points; seed 9001: Z 1.33 mm at 5, 1.30 at 15, 1.24 without the rule;
  // median of the four replicate runs: 1.32 at 30, 1.29 at 50 and without
  // the rule). True steps at 10 fps are under 7 mm.
  double max_step_mm = 50.0;
  void Check() const;
};

struct DepthSample {
  double time_s = 0;
  int64_t segment = 0;    // continuous stretch (a dataset's sequence): windows never cross into another
  bool measured = false;  // a pose measured in this frame (not held, not absent)
  Eigen::Vector3d tip_in_cam_mm = Eigen::Vector3d::Zero();
};

// The smoothed tip of samples[i] (samples in time order; every sample within
// the window of i must be in `samples`). Unmeasured samples, and measured
// ones without a neighbour on both sides, come back unchanged.
Eigen::Vector3d SmoothedTip(const std::deque<DepthSample>& samples, size_t i, const DepthSmoothingOptions& options);

// The same over a whole sequence at once.
std::vector<Eigen::Vector3d> SmoothDepths(const std::vector<DepthSample>& samples, const DepthSmoothingOptions& options);

}  // namespace lapose
