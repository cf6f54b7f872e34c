#include "lapose/camera/camera.h"

#include <cmath>
#include <opencv2/calib3d.hpp>

#include "lapose/util/error.h"

namespace lapose {
namespace {

// OpenCV's iterative undistortion stops after 5 iterations by default, which
// leaves tenths of a pixel on a wide-angle scope; iterate to convergence.
const cv::TermCriteria kUndistortCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 200, 1e-14);

}  // namespace

CameraModel::CameraModel(int width, int height, double fx, double fy, double cx, double cy,
                         std::vector<double> distortion)
    : width_(width), height_(height), K_(fx, 0, cx, 0, fy, cy, 0, 0, 1), dist_(std::move(distortion)) {}

CameraModel CameraModel::FromHorizontalFov(int width, int height, double hfov_deg) {
  const double f = 0.5 * width / std::tan(0.5 * hfov_deg * CV_PI / 180.0);
  return CameraModel(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0);
}

bool CameraModel::HasDistortion() const {
  for (double d : dist_)
    if (d != 0.0) return true;
  return false;
}

void CameraModel::Check() const {
  if (width_ <= 0 || height_ <= 0)
    throw InputError("camera: image size " + std::to_string(width_) + "x" + std::to_string(height_) +
                     " is not positive");
  if (!(fx() > 0 && fy() > 0) || !std::isfinite(fx()) || !std::isfinite(fy()))
    throw InputError("camera: focal lengths must be positive and finite (fx=" + std::to_string(fx()) +
                     ", fy=" + std::to_string(fy()) + ")");
  if (!std::isfinite(cx()) || !std::isfinite(cy()))
    throw InputError("camera: principal point is not finite");
  const size_t n = dist_.size();
  if (!(n == 0 || n == 4 || n == 5 || n == 8 || n == 12 || n == 14))
    throw InputError("camera: distortion_coefficients has " + std::to_string(n) +
                     " entries; OpenCV accepts 4, 5, 8, 12 or 14");
  for (double d : dist_)
    if (!std::isfinite(d)) throw InputError("camera: distortion coefficient is not finite");
}

CameraModel CameraModel::Load(const std::string& path) {
  cv::FileStorage fs;
  try {
    fs.open(path, cv::FileStorage::READ);
  } catch (const cv::Exception& e) {
    throw InputError("calibration file '" + path + "' is not valid OpenCV YAML/XML/JSON: " + e.err);
  }
  if (!fs.isOpened())
    throw InputError("cannot open calibration file '" + path + "': check the path (see docs/formats.md)");
  auto need = [&](const char* key) {
    cv::FileNode n = fs[key];
    if (n.empty())
      throw InputError("calibration file '" + path + "' lacks the key '" + key +
                       "' (expected image_width, image_height, camera_matrix, distortion_coefficients)");
    return n;
  };
  CameraModel cam;
  cam.width_ = static_cast<int>(need("image_width"));
  cam.height_ = static_cast<int>(need("image_height"));
  cv::Mat K, D;
  need("camera_matrix") >> K;
  if (K.rows != 3 || K.cols != 3)
    throw InputError("calibration file '" + path + "': camera_matrix must be 3x3");
  K.convertTo(K, CV_64F);
  cam.K_ = cv::Matx33d(K);
  cv::FileNode dn = fs["distortion_coefficients"];
  if (!dn.empty()) {
    dn >> D;
    D.convertTo(D, CV_64F);
    D = D.reshape(1, 1);
    cam.dist_.assign(D.ptr<double>(), D.ptr<double>() + D.cols);
  }
  try {
    cam.Check();
  } catch (const InputError& e) {
    throw InputError("calibration file '" + path + "': " + e.what());
  }
  return cam;
}

void CameraModel::Save(const std::string& path) const {
  cv::FileStorage fs(path, cv::FileStorage::WRITE);
  if (!fs.isOpened()) throw InputError("cannot write calibration file '" + path + "'");
  fs << "image_width" << width_ << "image_height" << height_;
  fs << "camera_matrix" << cv::Mat(K_);
  cv::Mat D(1, static_cast<int>(dist_.empty() ? 5 : dist_.size()), CV_64F, cv::Scalar(0));
  for (size_t i = 0; i < dist_.size(); ++i) D.at<double>(0, static_cast<int>(i)) = dist_[i];
  fs << "distortion_coefficients" << D;
}

cv::Point2d CameraModel::ProjectUndistorted(const Eigen::Vector3d& p) const {
  return {fx() * p.x() / p.z() + cx(), fy() * p.y() / p.z() + cy()};
}

cv::Point2d CameraModel::Project(const Eigen::Vector3d& p) const {
  if (!HasDistortion()) return ProjectUndistorted(p);
  return Project(std::vector<Eigen::Vector3d>{p})[0];
}

std::vector<cv::Point2d> CameraModel::Project(const std::vector<Eigen::Vector3d>& points) const {
  std::vector<cv::Point2d> out(points.size());
  if (points.empty()) return out;
  if (!HasDistortion()) {
    for (size_t i = 0; i < points.size(); ++i) out[i] = ProjectUndistorted(points[i]);
    return out;
  }
  std::vector<cv::Point3d> obj(points.size());
  for (size_t i = 0; i < points.size(); ++i) obj[i] = {points[i].x(), points[i].y(), points[i].z()};
  cv::projectPoints(obj, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K_, dist_, out);
  return out;
}

std::vector<cv::Point2d> CameraModel::UndistortToNormalized(const std::vector<cv::Point2d>& pixels) const {
  std::vector<cv::Point2d> out(pixels.size());
  if (pixels.empty()) return out;
  if (!HasDistortion()) {
    for (size_t i = 0; i < pixels.size(); ++i)
      out[i] = {(pixels[i].x - cx()) / fx(), (pixels[i].y - cy()) / fy()};
    return out;
  }
  cv::undistortPoints(pixels, out, K_, dist_, cv::noArray(), cv::noArray(), kUndistortCriteria);
  return out;
}

Eigen::Vector2d CameraModel::UndistortToNormalized(const cv::Point2d& pixel) const {
  const cv::Point2d n = UndistortToNormalized(std::vector<cv::Point2d>{pixel})[0];
  return {n.x, n.y};
}

cv::Point2d CameraModel::UndistortPixel(const cv::Point2d& pixel) const {
  const Eigen::Vector2d n = UndistortToNormalized(pixel);
  return {fx() * n.x() + cx(), fy() * n.y() + cy()};
}

std::vector<cv::Point2d> CameraModel::UndistortPixels(const std::vector<cv::Point2d>& pixels) const {
  std::vector<cv::Point2d> out = UndistortToNormalized(pixels);
  for (cv::Point2d& n : out) n = {fx() * n.x + cx(), fy() * n.y + cy()};
  return out;
}

cv::Point2d CameraModel::DistortPixel(const cv::Point2d& ideal) const {
  return Project(Eigen::Vector3d((ideal.x - cx()) / fx(), (ideal.y - cy()) / fy(), 1.0));
}

Eigen::Vector3d CameraModel::BackProject(const cv::Point2d& pixel) const {
  const Eigen::Vector2d n = UndistortToNormalized(pixel);
  return Eigen::Vector3d(n.x(), n.y(), 1.0).normalized();
}

bool CameraModel::InImage(const cv::Point2d& px, double margin_px) const {
  // Pixel centres run from 0 to W-1; the image area extends half a pixel further.
  return px.x >= -0.5 + margin_px && px.y >= -0.5 + margin_px && px.x <= width_ - 0.5 - margin_px &&
         px.y <= height_ - 0.5 - margin_px;
}

}  // namespace lapose
