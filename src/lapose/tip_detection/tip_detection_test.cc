#include "lapose/tip_detection/tip_detection.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "lapose/synth/test_scene.h"
#include "lapose/util/error.h"

namespace lapose {
namespace {

// The junction's signed error along the shaft (px, + toward the tip) against
// the near rim point's projection, the point the pose module expects, with
// the true edge lines as the module's input.
struct AlongErrors {
  double mean = 0, mean_abs = 0;
  int found = 0, fitted = 0;
};

AlongErrors MeasureAlong(const std::vector<TestFrame>& frames, const std::vector<cv::Mat>& images,
                         const CameraModel& cam, const TipDetectionOptions& o) {
  const TipDetector detector(o);
  AlongErrors e;
  for (size_t i = 0; i < frames.size(); ++i) {
    const TestFrame& f = frames[i];
    const EdgeLine2d &gl = f.gt.edge_left, &gr = f.gt.edge_right;
    const ImageSegment left{{gl.u0_px, gl.v0_px}, {gl.u1_px, gl.v1_px}};
    const ImageSegment right{{gr.u0_px, gr.v0_px}, {gr.u1_px, gr.v1_px}};
    cv::Mat grey;
    cv::cvtColor(images[i], grey, cv::COLOR_BGR2GRAY);
    const TipDetectionResult r = detector.Process(grey, left, right);
    if (!r.ok) continue;
    const cv::Point2d mt = 0.5 * (left.tip_px + right.tip_px), mb = 0.5 * (left.base_px + right.base_px);
    const cv::Point2d u = (mt - mb) * (1.0 / cv::norm(mt - mb));
    const double along = (r.junction_px - cam.Project(NearRimPoint(f.pose, 2.5))).dot(u);
    e.mean += along;
    e.mean_abs += std::abs(along);
    ++e.found;
    e.fitted += r.rim_fitted;
  }
  if (e.found > 0) {
    e.mean /= e.found;
    e.mean_abs /= e.found;
  }
  return e;
}

// The same frames blurred as a lens or motion blurs them: in light, then
// gamma-encoded again, as a camera writes video.
std::vector<cv::Mat> BlurredInLight(const std::vector<TestFrame>& frames, double sigma_px) {
  std::vector<cv::Mat> out;
  for (const TestFrame& f : frames) {
    cv::Mat x;
    f.bgr.convertTo(x, CV_32F, 1.0 / 255);
    cv::pow(x, 2.2, x);
    cv::GaussianBlur(x, x, cv::Size(), sigma_px);
    cv::pow(x, 1 / 2.2, x);
    x.convertTo(x, CV_8U, 255);
    out.push_back(x);
  }
  return out;
}

TEST(TipDetection, TheRimFitPutsTheJunctionOnTheNearRim) {
  CameraModel cam;
  const auto frames = CleanTestFrames(24, 11, &cam);
  ASSERT_GE(frames.size(), 15u);
  std::vector<cv::Mat> sharp;
  for (const TestFrame& f : frames) sharp.push_back(f.bgr);
  TipDetectionOptions median_only;
  median_only.rim_fit = false;
  const AlongErrors before = MeasureAlong(frames, sharp, cam, median_only);
  const AlongErrors after = MeasureAlong(frames, sharp, cam, TipDetectionOptions{});
  RecordProperty("median_profile_mean_along_px", std::to_string(before.mean));
  RecordProperty("rim_fit_mean_along_px", std::to_string(after.mean));
  RecordProperty("rim_fit_mean_abs_along_px", std::to_string(after.mean_abs));
  ASSERT_EQ(after.found, static_cast<int>(frames.size()));
  EXPECT_GE(after.fitted, after.found * 9 / 10);
  // The median across the band lags the arc toward the handle.
  EXPECT_LT(before.mean, -0.3);
  EXPECT_LT(std::abs(after.mean), 0.1);
  EXPECT_LT(after.mean_abs, 0.2);
  EXPECT_LT(after.mean_abs, 0.6 * before.mean_abs);
}

TEST(TipDetection, TheRimFitFindsABlurredRimInLinearLight) {
  CameraModel cam;
  const auto frames = CleanTestFrames(24, 12, &cam);
  ASSERT_GE(frames.size(), 15u);
  const auto blurred = BlurredInLight(frames, 1.5);
  TipDetectionOptions grey_levels;
  grey_levels.rim_gamma = 1.0;
  const AlongErrors in_grey = MeasureAlong(frames, blurred, cam, grey_levels);
  const AlongErrors in_light = MeasureAlong(frames, blurred, cam, TipDetectionOptions{});
  RecordProperty("grey_levels_mean_along_px", std::to_string(in_grey.mean));
  RecordProperty("linear_light_mean_along_px", std::to_string(in_light.mean));
  ASSERT_EQ(in_light.found, static_cast<int>(frames.size()));
  // Fitted on grey levels the blurred step leans toward the dark shaft.
  EXPECT_LT(in_grey.mean, -0.3);
  EXPECT_LT(std::abs(in_light.mean), 0.1);
  EXPECT_LT(in_light.mean_abs, 0.25);
}

TEST(TipDetection, OptionsRefuseNonsense) {
  TipDetectionOptions o;
  EXPECT_NO_THROW(o.Check());
  o.rim_gamma = 0;
  EXPECT_THROW(o.Check(), InputError);
  o = {};
  o.rim_min_columns = 2;
  EXPECT_THROW(o.Check(), InputError);
  o = {};
  o.rim_step_half_px = 0.1;
  EXPECT_THROW(o.Check(), InputError);
  o = {};
  o.band_fraction = 0;
  EXPECT_THROW(TipDetector{o}, InputError);
}

}  // namespace
}  // namespace lapose
