#include "lapose/camera/working_resolution.h"

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "lapose/util/error.h"

namespace lapose {

WorkingResolution::WorkingResolution(const CameraModel& input, double min_width_px)
    : input_size_(input.width(), input.height()), working_size_(input_size_), camera_(input) {
  if (!(min_width_px >= 0)) throw InputError("min_working_width_px must be >= 0 (px; 0: never upscale)");
  if (min_width_px <= 0 || input.width() <= 0 || input.width() >= min_width_px) return;
  const double s = min_width_px / input.width();
  working_size_ = cv::Size(static_cast<int>(std::lround(input.width() * s)),
                           static_cast<int>(std::lround(input.height() * s)));
  // cv::resize's own ratios, per axis (the rounding makes them differ).
  sx_ = static_cast<double>(working_size_.width) / input.width();
  sy_ = static_cast<double>(working_size_.height) / input.height();
  scaled_ = true;
  camera_ = CameraModel(working_size_.width, working_size_.height, input.fx() * sx_, input.fy() * sy_,
                        (input.cx() + 0.5) * sx_ - 0.5, (input.cy() + 0.5) * sy_ - 0.5, input.distortion());
}

cv::Mat WorkingResolution::Frame(const cv::Mat& input_frame, bool labels) const {
  if (!scaled_ || input_frame.size() != input_size_) return input_frame;
  cv::Mat out;
  cv::resize(input_frame, out, working_size_, 0, 0, labels ? cv::INTER_NEAREST : cv::INTER_LINEAR);
  return out;
}

cv::Point2d WorkingResolution::ToWorking(const cv::Point2d& p) const {
  if (!scaled_) return p;
  return {(p.x + 0.5) * sx_ - 0.5, (p.y + 0.5) * sy_ - 0.5};
}

cv::Point2d WorkingResolution::ToInput(const cv::Point2d& p) const {
  if (!scaled_) return p;
  return {(p.x + 0.5) / sx_ - 0.5, (p.y + 0.5) / sy_ - 0.5};
}

}  // namespace lapose
