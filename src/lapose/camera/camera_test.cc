#include "lapose/camera/camera.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <random>

#include "lapose/camera/working_resolution.h"
#include "lapose/util/error.h"

namespace lapose {
namespace {

CameraModel DistortedScope() {
  return CameraModel(1920, 1080, 1371.0, 1368.0, 955.2, 541.7, {-0.28, 0.09, 0.0008, -0.0005, -0.012});
}

TEST(Camera, FromFovMatchesConventions) {
  const CameraModel cam = CameraModel::FromHorizontalFov(1920, 1080, 70.0);
  EXPECT_NEAR(cam.fx(), 1371.0, 1.0);
  EXPECT_DOUBLE_EQ(cam.cx(), 959.5);
  EXPECT_DOUBLE_EQ(cam.cy(), 539.5);
  const cv::Point2d c = cam.Project(Eigen::Vector3d(0, 0, 100));
  EXPECT_DOUBLE_EQ(c.x, 959.5);
}

TEST(Camera, ProjectBackProjectRoundTripWithDistortion) {
  const CameraModel cam = DistortedScope();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 1919), v(0, 1079);
  for (int i = 0; i < 200; ++i) {
    const cv::Point2d px(u(rng), v(rng));
    const Eigen::Vector3d ray = cam.BackProject(px);
    EXPECT_NEAR(ray.norm(), 1.0, 1e-12);
    const cv::Point2d back = cam.Project(ray * 87.0);
    EXPECT_NEAR(back.x, px.x, 1e-6);
    EXPECT_NEAR(back.y, px.y, 1e-6);
  }
}

// UndistortPixel(s) and DistortPixel are inverses; the vector form agrees
// with the single-pixel one.
TEST(Camera, UndistortAndDistortPixelsRoundTrip) {
  const CameraModel cam = DistortedScope();
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(0, 1919), v(0, 1079);
  std::vector<cv::Point2d> px(100);
  for (cv::Point2d& p : px) p = {u(rng), v(rng)};
  const std::vector<cv::Point2d> ideal = cam.UndistortPixels(px);
  ASSERT_EQ(ideal.size(), px.size());
  double moved = 0;
  for (size_t i = 0; i < px.size(); ++i) {
    const cv::Point2d one = cam.UndistortPixel(px[i]);
    EXPECT_NEAR(one.x, ideal[i].x, 1e-9);
    EXPECT_NEAR(one.y, ideal[i].y, 1e-9);
    const cv::Point2d back = cam.DistortPixel(ideal[i]);
    EXPECT_NEAR(back.x, px[i].x, 1e-6);
    EXPECT_NEAR(back.y, px[i].y, 1e-6);
    moved = std::max(moved, cv::norm(ideal[i] - px[i]));
  }
  EXPECT_GT(moved, 5.0);  // the scope does distort: not an identity
}

TEST(Camera, SaveLoadRoundTripAndOpenCvSampleFormat) {
  const auto dir = std::filesystem::temp_directory_path();
  const std::string path = (dir / "lapose_cam.yaml").string();
  DistortedScope().Save(path);
  const CameraModel back = CameraModel::Load(path);
  EXPECT_EQ(back.width(), 1920);
  EXPECT_DOUBLE_EQ(back.fy(), 1368.0);
  ASSERT_EQ(back.distortion().size(), 5u);
  EXPECT_DOUBLE_EQ(back.distortion()[0], -0.28);

  // Exactly the layout OpenCV's calibration sample writes (extra keys ignored).
  const std::string sample = (dir / "lapose_sample.yml").string();
  std::ofstream(sample) << "%YAML:1.0\n---\ncalibration_time: \"x\"\nnr_of_frames: 20\nimage_width: 640\n"
                           "image_height: 480\nflags: 0\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n"
                           "   dt: d\n   data: [ 500., 0., 319.5, 0., 500., 239.5, 0., 0., 1. ]\n"
                           "distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n"
                           "   data: [ 0.1, -0.2, 0., 0., 0.05 ]\navg_reprojection_error: 0.3\n";
  const CameraModel s = CameraModel::Load(sample);
  EXPECT_EQ(s.width(), 640);
  EXPECT_DOUBLE_EQ(s.fx(), 500.0);
  EXPECT_DOUBLE_EQ(s.distortion()[4], 0.05);
}

TEST(Camera, BadFilesAreClearErrors) {
  const auto dir = std::filesystem::temp_directory_path();
  EXPECT_THROW(CameraModel::Load((dir / "nope.yaml").string()), InputError);
  const std::string missing = (dir / "lapose_missing.yaml").string();
  std::ofstream(missing) << "%YAML:1.0\nimage_width: 640\nimage_height: 480\n";
  try {
    CameraModel::Load(missing);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("camera_matrix"), std::string::npos);
  }
  const std::string negative = (dir / "lapose_neg.yaml").string();
  std::ofstream(negative) << "%YAML:1.0\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n"
                             "   rows: 3\n   cols: 3\n   dt: d\n   data: [ -5., 0., 319.5, 0., 500., 239.5, 0., 0., 1. ]\n";
  EXPECT_THROW(CameraModel::Load(negative), InputError);
}

}  // namespace
}  // namespace lapose

namespace lapose {
namespace {

// The working resolution keeps every ray: a 3D point projects to input
// pixel p in the input camera and to ToWorking(p) in the working camera,
// with distortion; frames at or above the minimum width are left alone.
TEST(WorkingResolution, UpscalesNarrowFramesAndKeepsEveryRay) {
  const CameraModel input(640, 360, 417.0, 417.0, 319.5, 179.5, {-0.09, 0.02, 0.0, 0.0, 0.0});
  const WorkingResolution w(input, 1280);
  ASSERT_TRUE(w.scaled());
  EXPECT_EQ(w.working_size(), cv::Size(1280, 720));
  EXPECT_EQ(w.camera().width(), 1280);
  EXPECT_DOUBLE_EQ(w.camera().cx(), 639.5);  // the image centre stays the centre
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> xy(-30, 30), z(60, 160);
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3d p(xy(rng), xy(rng), z(rng));
    const cv::Point2d in = input.Project(p), work = w.camera().Project(p);
    EXPECT_NEAR(cv::norm(w.ToWorking(in) - work), 0.0, 1e-9);
    EXPECT_NEAR(cv::norm(w.ToInput(work) - in), 0.0, 1e-9);
  }
  // A frame's content lands where ToWorking says: a bright pixel's centre.
  cv::Mat frame(360, 640, CV_8UC3, cv::Scalar::all(0));
  frame.at<cv::Vec3b>(100, 200) = cv::Vec3b(255, 255, 255);
  const cv::Mat up = w.Frame(frame);
  ASSERT_EQ(up.size(), cv::Size(1280, 720));
  cv::Mat grey;
  cv::extractChannel(up, grey, 0);
  cv::Moments m = cv::moments(grey);
  EXPECT_NEAR(m.m10 / m.m00, w.ToWorking({200, 100}).x, 0.01);
  EXPECT_NEAR(m.m01 / m.m00, w.ToWorking({200, 100}).y, 0.01);
  // Another size passes through; wide frames and 0 are never scaled.
  EXPECT_EQ(w.Frame(cv::Mat(100, 100, CV_8UC3)).size(), cv::Size(100, 100));
  EXPECT_FALSE(WorkingResolution(CameraModel::FromHorizontalFov(1920, 1080, 70), 1280).scaled());
  EXPECT_FALSE(WorkingResolution(input, 0).scaled());
  EXPECT_THROW(WorkingResolution(input, -1), InputError);
}

}  // namespace
}  // namespace lapose
