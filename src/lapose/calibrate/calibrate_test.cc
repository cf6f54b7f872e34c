#include "lapose/calibrate/calibrate.h"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>

#include "lapose/util/error.h"
#include "lapose/util/random.h"

namespace lapose {
namespace {

TEST(Calibrate, RecoversKnownIntrinsicsFromSyntheticChessboards) {
  const CameraModel truth(800, 600, 640.0, 636.0, 401.3, 297.8, {-0.18, 0.05, 0.0, 0.0, 0.0});
  CalibrateOptions board;
  board.board_cols = 9;
  board.board_rows = 6;
  board.square_mm = 5.0;
  Rng rng(21);
  std::vector<CalibrationView> views;
  for (int i = 0; i < 14; ++i) {
    // Board centre 60-90 mm in front, tilted up to ~35°, spread over the image.
    const cv::Vec3d rvec(rng.Uniform(-0.6, 0.6), rng.Uniform(-0.6, 0.6), rng.Uniform(-0.4, 0.4));
    cv::Matx33d R;
    cv::Rodrigues(rvec, R);
    const cv::Vec3d centre_board(25, 17.5, 0);
    const cv::Vec3d centre_cam(rng.Uniform(-12, 12), rng.Uniform(-9, 9), rng.Uniform(60, 90));
    const cv::Vec3d t = centre_cam - R * centre_board;
    views.push_back({"view" + std::to_string(i), RenderChessboard(truth, R, t, board)});
  }
  const CalibrationResult r = Calibrate(views, board);
  EXPECT_GE(r.views_used.size(), 10u);
  EXPECT_LT(std::abs(r.camera.fx() - truth.fx()) / truth.fx(), 0.005) << r.camera.fx();
  EXPECT_LT(std::abs(r.camera.fy() - truth.fy()) / truth.fy(), 0.005) << r.camera.fy();
  EXPECT_NEAR(r.camera.cx(), truth.cx(), 3.0);
  EXPECT_NEAR(r.camera.cy(), truth.cy(), 3.0);
  EXPECT_NEAR(r.camera.distortion()[0], truth.distortion()[0], 0.03);
  EXPECT_GT(r.rms_px, 0.0);
  EXPECT_LT(r.rms_px, 0.25);
  RecordProperty("reprojection_rms_px", std::to_string(r.rms_px));
  RecordProperty("fx_error_percent", std::to_string(100 * std::abs(r.camera.fx() - truth.fx()) / truth.fx()));
}

TEST(Calibrate, TooFewBoardViewsIsAClearError) {
  CalibrateOptions o;
  std::vector<CalibrationView> views = {{"blank", cv::Mat(480, 640, CV_8UC3, cv::Scalar(128, 128, 128))}};
  try {
    Calibrate(views, o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("found in 0 of 1"), std::string::npos) << e.what();
  }
  o.board_cols = o.board_rows = 7;
  EXPECT_THROW(o.Check(), InputError);
}

}  // namespace
}  // namespace lapose
