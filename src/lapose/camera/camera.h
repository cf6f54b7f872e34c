// The scope camera: OpenCV pinhole intrinsics plus OpenCV's distortion model.
//
// Frames and units follow shared conventions: camera frame x right, y down,
// z forward, millimetres; pixel (0,0) is the centre of the top-left pixel.
// Files are cv::FileStorage YAML with the keys OpenCV's calibration sample
// writes (image_width, image_height, camera_matrix, distortion_coefficients), so
// any calibration OpenCV's tools produce loads as is.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace lapose {

class CameraModel {
 public:
  CameraModel() = default;
  CameraModel(int width, int height, double fx, double fy, double cx, double cy,
              std::vector<double> distortion = {});

  // A distortion-free camera of the given size and horizontal field of view,
  // principal point at the image centre ((W-1)/2, (H-1)/2).
  static CameraModel FromHorizontalFov(int width, int height, double hfov_deg);

  // Throws InputError naming `path` and the bad key on a missing file, missing
  // key, wrong shape or an impossible value.
  static CameraModel Load(const std::string& path);
  void Save(const std::string& path) const;

  // Throws InputError if the intrinsics are unusable (size, focal, coefficients).
  void Check() const;

  int width() const { return width_; }
  int height() const { return height_; }
  double fx() const { return K_(0, 0); }
  double fy() const { return K_(1, 1); }
  double cx() const { return K_(0, 2); }
  double cy() const { return K_(1, 2); }
  const cv::Matx33d& K() const { return K_; }
  const std::vector<double>& distortion() const { return dist_; }
  bool HasDistortion() const;

  // Pixel of a camera-frame point (z > 0), distortion applied.
  cv::Point2d Project(const Eigen::Vector3d& point_in_cam) const;
  std::vector<cv::Point2d> Project(const std::vector<Eigen::Vector3d>& points_in_cam) const;
  // Pixel of a point in the ideal (undistorted) image with the same K.
  cv::Point2d ProjectUndistorted(const Eigen::Vector3d& point_in_cam) const;

  // Normalised image coordinates (x/z, y/z) of a distorted pixel.
  std::vector<cv::Point2d> UndistortToNormalized(const std::vector<cv::Point2d>& pixels) const;
  Eigen::Vector2d UndistortToNormalized(const cv::Point2d& pixel) const;
  // Distorted pixel -> pixel of the ideal camera with the same K (one
  // undistortion call for the whole vector in the second form).
  cv::Point2d UndistortPixel(const cv::Point2d& pixel) const;
  std::vector<cv::Point2d> UndistortPixels(const std::vector<cv::Point2d>& pixels) const;
  // The inverse: pixel of the ideal camera -> distorted pixel.
  cv::Point2d DistortPixel(const cv::Point2d& ideal_pixel) const;
  // Unit viewing ray (camera frame) through a distorted pixel.
  Eigen::Vector3d BackProject(const cv::Point2d& pixel) const;

  // True when the pixel centre lies within the image, with `margin_px` inside.
  bool InImage(const cv::Point2d& pixel, double margin_px = 0.0) const;

 private:
  int width_ = 0;
  int height_ = 0;
  cv::Matx33d K_ = cv::Matx33d::eye();
  std::vector<double> dist_;
};

}  // namespace lapose
