#include "lapose/pose_estimation/depth_smoothing.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>

#include "lapose/util/error.h"
#include "lapose/util/random.h"

namespace lapose {
namespace {

// A tip moving steadily (10 fps), 2 mm a frame toward the camera and sideways.
Eigen::Vector3d TrueTip(int i) { return {-20.0 + 1.5 * i, 5.0 - 0.5 * i, 130.0 - 2.0 * i}; }

std::vector<DepthSample> Samples(int n, double depth_noise_mm, uint64_t seed) {
  Rng rng(seed);
  std::vector<DepthSample> s(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d t = TrueTip(i);
    s[i] = {0.1 * i, 0, true, t * (1.0 + depth_noise_mm * rng.Normal() / t.norm())};
  }
  return s;
}

// Sine of the angle between two rays (acos loses precision near 0).
double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return a.normalized().cross(b.normalized()).norm();
}

TEST(DepthSmoothing, AveragesIndependentDepthErrorsAlongTheRayWithoutLag) {
  DepthSmoothingOptions o;
  o.half_window_s = 0.1;  // three frames at 10 fps
  // Steady motion, no noise: nothing moves (no lag, no bias), ends included.
  const std::vector<DepthSample> clean = Samples(30, 0.0, 1);
  const std::vector<Eigen::Vector3d> same = SmoothDepths(clean, o);
  for (int i = 0; i < 30; ++i) EXPECT_LT((same[i] - TrueTip(i)).norm(), 0.02) << i;
  // Independent depth noise of 1.5 mm: the mean error falls by about √3 in
  // the interior, and every point stays on its own ray (its pixel).
  const std::vector<DepthSample> noisy = Samples(400, 1.5, 2);
  const std::vector<Eigen::Vector3d> smooth = SmoothDepths(noisy, o);
  double raw_err = 0, smooth_err = 0;
  for (int i = 1; i < 399; ++i) {
    raw_err += (noisy[i].tip_in_cam_mm - TrueTip(i)).norm();
    smooth_err += (smooth[i] - TrueTip(i)).norm();
    EXPECT_LT(AngleBetween(smooth[i], noisy[i].tip_in_cam_mm), 1e-12) << i;
  }
  RecordProperty("raw_mean_mm", std::to_string(raw_err / 398));
  RecordProperty("smoothed_mean_mm", std::to_string(smooth_err / 398));
  EXPECT_LT(smooth_err, 0.7 * raw_err);
  EXPECT_GT(smooth_err, 0.45 * raw_err);  // three samples, not more
  // Off: unchanged.
  o.half_window_s = 0;
  const std::vector<Eigen::Vector3d> off = SmoothDepths(noisy, o);
  for (int i = 0; i < 400; ++i) EXPECT_EQ((off[i] - noisy[i].tip_in_cam_mm).norm(), 0.0);
}

TEST(DepthSmoothing, TheWindowStaysCentredAtGapsEndsAndJumps) {
  DepthSmoothingOptions o;
  o.half_window_s = 0.25;  // up to two frames a side at 10 fps
  std::vector<DepthSample> s = Samples(12, 0.0, 3);
  // Depth errors +3 / -3 mm alternating: a centred mean of an odd count
  // shrinks them, a lopsided one would shift the point.
  for (int i = 0; i < 12; ++i) s[i].tip_in_cam_mm *= 1.0 + (i % 2 ? -3.0 : 3.0) / s[i].tip_in_cam_mm.norm();
  const std::deque<DepthSample> d(s.begin(), s.end());
  auto err = [&](const std::deque<DepthSample>& q, size_t i) { return (SmoothedTip(q, i, o) - TrueTip(i)).norm(); };
  EXPECT_NEAR(err(d, 0), 3.0, 1e-6);          // the first frame has no left side: unchanged
  EXPECT_LT(err(d, 1), 1.1);                  // one a side: (3 - 3 + 3) / 3 ± the motion's own curvature
  EXPECT_LT(err(d, 5), 0.7);                  // two a side: 3 / 5
  // Frame 6 without a pose: unchanged itself, and it ends its neighbours'
  // windows on its side (frame 7 after it would make frame 5's window
  // lopsided in time: a lag on moving tools).
  std::deque<DepthSample> gap = d;
  gap[6].measured = false;
  EXPECT_EQ((SmoothedTip(gap, 6, o) - gap[6].tip_in_cam_mm).norm(), 0.0);
  EXPECT_NEAR(err(gap, 5), 3.0, 1e-6);
  EXPECT_LT(err(gap, 4), 1.1);  // one a side: 3 and 5
  // A jump (a cut in the video: 80 mm) ends the window on that side.
  std::deque<DepthSample> jump = d;
  jump[7].tip_in_cam_mm += Eigen::Vector3d(0, 0, 80);
  EXPECT_NEAR(err(jump, 6), 3.0, 1e-6);  // the right side ends at once: no neighbours, unchanged
  // ... and is not averaged into its neighbours, which keep a centred window without it.
  EXPECT_LT(err(jump, 5), 1.1);
  // Another segment (a dataset's next sequence) ends it too, however near.
  std::deque<DepthSample> cut = d;
  for (size_t i = 7; i < cut.size(); ++i) cut[i].segment = 1;
  EXPECT_NEAR(err(cut, 6), 3.0, 1e-6);
  EXPECT_NEAR(err(cut, 7), 3.0, 1e-6);
  EXPECT_LT(err(cut, 8), 1.1);
}

TEST(DepthSmoothing, OptionsCheckNamesTheBadValue) {
  DepthSmoothingOptions o;
  o.half_window_s = -1;
  EXPECT_THROW(o.Check(), InputError);
  o.half_window_s = 0.1;
  o.max_step_mm = 0;
  EXPECT_THROW(o.Check(), InputError);
  o.max_step_mm = 15;
  EXPECT_NO_THROW(o.Check());
}

}  // namespace
}  // namespace lapose
