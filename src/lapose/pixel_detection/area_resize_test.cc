#include "lapose/pixel_detection/area_resize.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <vector>

namespace lapose {
namespace {

cv::Mat Noise(cv::Size size, int type, int seed) {
  cv::Mat m(size, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  return m;
}

TEST(ResizeArea, EqualsOpenCvsAreaResizeByteForByte) {
  // The 3x path (1080p's second step, odd sizes, a one-pixel output) and
  // sizes and types that go to cv::resize; every one must be cv::resize's
  // bytes, since the detector was trained on them.
  struct Case {
    cv::Size src, dst;
    int type;
  };
  const std::vector<Case> cases = {{{960, 540}, {320, 180}, CV_8UC3}, {{3, 3}, {1, 1}, CV_8UC3},
                                   {{63, 33}, {21, 11}, CV_8UC3},    {{960, 540}, {480, 270}, CV_8UC3},
                                   {{1000, 600}, {320, 192}, CV_8UC3}, {{960, 540}, {320, 180}, CV_8UC1}};
  int seed = 1;
  for (const Case& c : cases) {
    const cv::Mat src = Noise(c.src, c.type, seed++);
    cv::Mat want, got(c.dst, c.type, cv::Scalar::all(7));
    cv::resize(src, want, c.dst, 0, 0, cv::INTER_AREA);
    ResizeArea(src, got);
    EXPECT_EQ(cv::norm(want, got, cv::NORM_INF), 0.0) << c.src << " -> " << c.dst;
  }
  // Flat blocks of every value and sums on each side of a half: exact.
  cv::Mat ramp(3, 3 * 256, CV_8UC3);
  for (int x = 0; x < ramp.cols; ++x)
    for (int y = 0; y < 3; ++y) ramp.at<cv::Vec3b>(y, x) = cv::Vec3b(x / 3, (x + y) % 256, (7 * x + y) % 256);
  cv::Mat want, got(1, 256, CV_8UC3);
  cv::resize(ramp, want, got.size(), 0, 0, cv::INTER_AREA);
  ResizeArea(ramp, got);
  EXPECT_EQ(cv::norm(want, got, cv::NORM_INF), 0.0);
}

TEST(ResizeArea, WritesIntoTheGivenViewOnly) {
  // The detector passes the letterbox canvas's top-left view: the padding
  // around it must stay as it was.
  cv::Mat canvas(192, 320, CV_8UC3, cv::Scalar::all(0));
  cv::Mat view = canvas(cv::Rect(0, 0, 320, 180));
  ResizeArea(Noise({960, 540}, CV_8UC3, 9), view);
  EXPECT_EQ(view.data, canvas.data);
  EXPECT_EQ(cv::countNonZero(canvas(cv::Rect(0, 180, 320, 12)).reshape(1)), 0);
  EXPECT_GT(cv::countNonZero(view.reshape(1)), 0);
}

}  // namespace
}  // namespace lapose
