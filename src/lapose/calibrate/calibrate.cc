#include "lapose/calibrate/calibrate.h"

#include <algorithm>
#include <filesystem>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "lapose/synth/background.h"
#include "lapose/util/error.h"

namespace lapose {

void CalibrateOptions::Check() const {
  if (board_cols < 3 || board_rows < 3) throw InputError("calibrate: the board needs at least 3x3 inner corners");
  if (board_cols == board_rows)
    throw InputError("calibrate: use a board with different column and row counts (e.g. 9x6), else its orientation is ambiguous");
  if (!(square_mm > 0)) throw InputError("calibrate: --square-mm must be positive");
  if (max_views < 3) throw InputError("calibrate: --max-views must be at least 3");
  if (distortion_coefficients != 5 && distortion_coefficients != 8)
    throw InputError("calibrate: distortion_coefficients must be 5 or 8");
}

std::vector<CalibrationView> LoadCalibrationViews(const std::string& path, const CalibrateOptions& o) {
  namespace fs = std::filesystem;
  std::vector<CalibrationView> views;
  if (fs::is_directory(path)) {
    for (const auto& file : ListImages(path)) {
      cv::Mat img = cv::imread(file, cv::IMREAD_COLOR);
      if (img.empty()) throw InputError("cannot read image '" + file + "'");
      views.push_back({fs::path(file).filename().string(), img});
    }
    return views;
  }
  if (!fs::exists(path)) throw InputError("calibration input '" + path + "' does not exist");
  cv::VideoCapture cap(path);
  if (!cap.isOpened()) throw InputError("cannot open '" + path + "' as a video or image folder");
  const int n = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_COUNT));
  const int stride = std::max(1, n > 0 ? n / o.max_views : 1);
  cv::Mat frame;
  for (int i = 0; cap.read(frame); ++i) {
    if (i % stride == 0 && static_cast<int>(views.size()) < o.max_views)
      views.push_back({"frame " + std::to_string(i), frame.clone()});
  }
  if (views.empty()) throw InputError("video '" + path + "' has no readable frames");
  return views;
}

CalibrationResult Calibrate(const std::vector<CalibrationView>& views, const CalibrateOptions& o) {
  o.Check();
  if (views.empty()) throw InputError("calibrate: no images");
  const cv::Size pattern(o.board_cols, o.board_rows);
  std::vector<cv::Point3f> board;
  for (int r = 0; r < o.board_rows; ++r)
    for (int c = 0; c < o.board_cols; ++c)
      board.emplace_back(static_cast<float>((c + 1) * o.square_mm), static_cast<float>((r + 1) * o.square_mm), 0.f);
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  CalibrationResult res;
  const cv::Size size = views[0].image.size();
  for (const auto& v : views) {
    ++res.views_tried;
    if (v.image.size() != size)
      throw InputError("calibrate: '" + v.name + "' is " + std::to_string(v.image.cols) + "x" +
                       std::to_string(v.image.rows) + ", the first image is " + std::to_string(size.width) + "x" +
                       std::to_string(size.height) + "; all views must share one size");
    cv::Mat gray;
    cv::cvtColor(v.image, gray, cv::COLOR_BGR2GRAY);
    std::vector<cv::Point2f> corners;
    if (!cv::findChessboardCorners(gray, pattern, corners,
                                   cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK))
      continue;
    cv::cornerSubPix(gray, corners, cv::Size(7, 7), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 60, 1e-4));
    obj.push_back(board);
    img.push_back(corners);
    res.views_used.push_back(v.name);
  }
  if (img.size() < 3)
    throw InputError("calibrate: the " + std::to_string(o.board_cols) + "x" + std::to_string(o.board_rows) +
                     " board was found in " + std::to_string(img.size()) + " of " + std::to_string(res.views_tried) +
                     " views; at least 3 are needed (check --board, lighting, and that the whole board is visible)");
  cv::Mat K, D;
  std::vector<cv::Mat> rvecs, tvecs;
  cv::Mat std_in, std_ex, per_view;
  const int flags = o.distortion_coefficients == 8 ? cv::CALIB_RATIONAL_MODEL : 0;
  res.rms_px = cv::calibrateCamera(obj, img, size, K, D, rvecs, tvecs, std_in, std_ex, per_view, flags);
  for (int i = 0; i < per_view.rows; ++i) res.view_rms_px.push_back(per_view.at<double>(i));
  D = D.reshape(1, 1);
  std::vector<double> dist(D.ptr<double>(), D.ptr<double>() + D.cols);
  res.camera = CameraModel(size.width, size.height, K.at<double>(0, 0), K.at<double>(1, 1), K.at<double>(0, 2),
                           K.at<double>(1, 2), dist);
  return res;
}

cv::Mat RenderChessboard(const CameraModel& camera, const cv::Matx33d& R, const cv::Vec3d& t,
                         const CalibrateOptions& b) {
  const int W = camera.width(), H = camera.height();
  cv::Mat out(H, W, CV_8UC3);
  const cv::Matx33d Rt = R.t();
  const cv::Vec3d centre_board = -(Rt * t);
  const double sq = b.square_mm;
  const double w_mm = (b.board_cols + 1) * sq, h_mm = (b.board_rows + 1) * sq;
  // 3×3 supersampling so corners are located to a fraction of a pixel.
  // Undistortion is iterative and slow per point; the undistorted coordinates
  // are a smooth field, so they are computed on a 4-px grid and interpolated.
  constexpr int kS = 3, kG = 4;
  const int gw = W / kG + 2, gh = H / kG + 2;
  std::vector<cv::Point2d> grid;
  for (int gy = 0; gy < gh; ++gy)
    for (int gx = 0; gx < gw; ++gx) grid.emplace_back(gx * kG - 0.5, gy * kG - 0.5);
  const std::vector<cv::Point2d> gn = camera.UndistortToNormalized(grid);
  auto normalized = [&](double u, double v) {
    const double fx = (u + 0.5) / kG, fy = (v + 0.5) / kG;
    const int x0 = std::clamp(static_cast<int>(fx), 0, gw - 2), y0 = std::clamp(static_cast<int>(fy), 0, gh - 2);
    const double ax = fx - x0, ay = fy - y0;
    const cv::Point2d& a = gn[y0 * gw + x0];
    const cv::Point2d& b = gn[y0 * gw + x0 + 1];
    const cv::Point2d& c = gn[(y0 + 1) * gw + x0];
    const cv::Point2d& d = gn[(y0 + 1) * gw + x0 + 1];
    return (1 - ax) * (1 - ay) * a + ax * (1 - ay) * b + (1 - ax) * ay * c + ax * ay * d;
  };
  cv::parallel_for_(cv::Range(0, H), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y) {
      for (int x = 0; x < W; ++x) {
        double sum = 0;
        for (int s = 0; s < kS * kS; ++s) {
          const cv::Point2d q = normalized(x + ((s % kS) - 1.0) / kS, y + ((s / kS) - 1.0) / kS);
          const cv::Vec3d rb = Rt * cv::Vec3d(q.x, q.y, 1.0);
          double v = 0.35;  // the desk around the board
          if (std::abs(rb[2]) > 1e-12) {
            const double lam = -centre_board[2] / rb[2];
            if (lam > 0) {
              const double bx = centre_board[0] + lam * rb[0], by = centre_board[1] + lam * rb[1];
              const double mx = bx + sq, my = by + sq;  // one-square white margin
              if (mx >= 0 && my >= 0 && mx < w_mm + 2 * sq && my < h_mm + 2 * sq) {
                v = 0.92;
                if (bx >= 0 && by >= 0 && bx < w_mm && by < h_mm) {
                  const int cx = static_cast<int>(bx / sq), cy = static_cast<int>(by / sq);
                  v = ((cx + cy) % 2 == 0) ? 0.08 : 0.92;
                }
              }
            }
          }
          sum += v;
        }
        const uint8_t g = cv::saturate_cast<uint8_t>(255.0 * sum / (kS * kS));
        out.at<cv::Vec3b>(y, x) = cv::Vec3b(g, g, g);
      }
    }
  });
  return out;
}

}  // namespace lapose
