// Scope intrinsics from chessboard views, through OpenCV's calibration
// (findChessboardCorners, cornerSubPix, calibrateCamera). Users need their
// scope's intrinsics before any 3D pose means anything.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "lapose/camera/camera.h"

namespace lapose {

struct CalibrateOptions {
  // Inner corners of the chessboard (columns × rows), and the square size (mm).
  int board_cols = 9;
  int board_rows = 6;
  double square_mm = 5.0;
  // From a video: use at most this many frames, spread evenly over it.
  int max_views = 40;
  // Distortion model: 5 coefficients (k1 k2 p1 p2 k3), or 8 with the rational model.
  int distortion_coefficients = 5;
  void Check() const;
};

struct CalibrationResult {
  CameraModel camera;
  double rms_px = 0;             // overall reprojection RMS
  std::vector<double> view_rms_px;
  std::vector<std::string> views_used;
  int views_tried = 0;
};

// Named images (file names or "frame N").
struct CalibrationView {
  std::string name;
  cv::Mat image;
};

// Frames from a folder of images or from a video file (evenly subsampled).
std::vector<CalibrationView> LoadCalibrationViews(const std::string& path, const CalibrateOptions& options);

// Throws InputError when fewer than 3 views show the whole board.
CalibrationResult Calibrate(const std::vector<CalibrationView>& views, const CalibrateOptions& options);

// A synthetic chessboard photo: the board plane (z = 0 in board mm, origin at
// the outer corner of the first square, one-square white margin) seen by
// `camera` at board-to-camera pose (R, t). For tests and for checking a setup.
cv::Mat RenderChessboard(const CameraModel& camera, const cv::Matx33d& cam_from_board_R,
                         const cv::Vec3d& cam_from_board_t, const CalibrateOptions& board);

}  // namespace lapose
