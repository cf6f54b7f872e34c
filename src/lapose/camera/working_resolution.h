// The resolution the geometry stages work at, for scopes below it.
//
// Why: the contour, edge, tip and pose stages and the learned edge refiner
// were tuned and trained on 1080p frames, where a 5 mm shaft is 50-100 px
// wide. On smaller frames their fixed pixel scales (the refiner's 48 px
// strips, the edge search's spans) see both sides of a 20 px shaft at once
// and the pose falls apart. Measured on the unseen-scope test set rendered
// at other sizes (learned points, live, mean depth and orientation error):
// 1920: 0.39 mm, 0.25°; 1280: 0.47 mm, 0.34°; 960: 5.4 mm, 4.0°; 640: 27 mm,
// 62°. With the geometry on frames upscaled (bilinear) to 1280 wide: 960:
// 0.55 mm, 0.29°; 640: 1.30 mm, 2.15° (models/README.md, "Small frames").
// Upscaled copies of the 640 set written to disk chose the width: to 960
// 10.9 mm, 1280 1.5 mm, 1600 2.8 mm, 1920 3.8 mm; 1280 frames upscaled to
// 1920 0.79 mm against 0.47 native. So frames narrower than 1280 px are
// upscaled to 1280 and the camera with them; wider ones are left alone.
//
// Pixel centres at integer coordinates (conventions.md), as cv::resize
// maps them: input u = (working u + 0.5) / sx − 0.5.
#pragma once

#include <opencv2/core.hpp>

#include "lapose/camera/camera.h"

namespace lapose {

class WorkingResolution {
 public:
  // Identity (no scaling).
  WorkingResolution() = default;
  // For frames of `input`'s size: upscaled to min_width_px wide (aspect
  // kept) when narrower, else as they are; min_width_px 0: never scaled.
  WorkingResolution(const CameraModel& input, double min_width_px);

  bool scaled() const { return scaled_; }
  const cv::Size& input_size() const { return input_size_; }
  const cv::Size& working_size() const { return working_size_; }
  double scale_x() const { return sx_; }
  double scale_y() const { return sy_; }
  // The input camera at the working size (same rays for the same content).
  const CameraModel& camera() const { return camera_; }
  // A frame of the input size at the working size (bilinear; labels:
  // nearest). Another size or unscaled: the frame itself.
  cv::Mat Frame(const cv::Mat& input_frame, bool labels = false) const;
  cv::Point2d ToWorking(const cv::Point2d& input_px) const;
  cv::Point2d ToInput(const cv::Point2d& working_px) const;

 private:
  bool scaled_ = false;
  cv::Size input_size_, working_size_;
  double sx_ = 1, sy_ = 1;
  CameraModel camera_;
};

}  // namespace lapose
