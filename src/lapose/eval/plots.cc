#include "lapose/eval/plots.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

namespace lapose {

cv::Scalar PlotColour(int i) {
  static const cv::Scalar c[] = {{180, 119, 31}, {14, 127, 255}, {44, 160, 44}, {40, 39, 214}, {189, 103, 148},
                                 {75, 86, 140},  {194, 119, 227}, {127, 127, 127}, {34, 189, 188}};
  return c[i % 9];
}

cv::Mat LinePlot(const std::string& title, const std::string& x_label, const std::string& y_label,
                 const std::vector<PlotSeries>& series, cv::Size size) {
  cv::Mat img(size, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 80, right = 230, top = 40, bottom = 60;
  const cv::Rect area(left, top, size.width - left - right, size.height - top - bottom);
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto& s : series)
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.y[i])) continue;
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]);
      y1 = std::max(y1, s.y[i]);
    }
  if (x0 > x1) {
    x0 = 0;
    x1 = 1;
    y0 = 0;
    y1 = 1;
  }
  if (x1 - x0 < 1e-12) x1 = x0 + 1;
  const double pad = std::max(1e-9, 0.08 * (y1 - y0));
  y0 -= pad;
  y1 += pad;
  auto to_px = [&](double x, double y) {
    return cv::Point(cvRound(area.x + (x - x0) / (x1 - x0) * area.width),
                     cvRound(area.y + area.height - (y - y0) / (y1 - y0) * area.height));
  };
  const cv::Scalar axis(60, 60, 60), grid(225, 225, 225);
  for (int k = 0; k <= 5; ++k) {
    const double xv = x0 + k * (x1 - x0) / 5, yv = y0 + k * (y1 - y0) / 5;
    cv::line(img, to_px(xv, y0), to_px(xv, y1), grid, 1);
    cv::line(img, to_px(x0, yv), to_px(x1, yv), grid, 1);
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%.3g", xv);
    cv::putText(img, buf, to_px(xv, y0) + cv::Point(-15, 20), cv::FONT_HERSHEY_SIMPLEX, 0.45, axis, 1, cv::LINE_AA);
    std::snprintf(buf, sizeof(buf), "%.3g", yv);
    cv::putText(img, buf, to_px(x0, yv) + cv::Point(-70, 5), cv::FONT_HERSHEY_SIMPLEX, 0.45, axis, 1, cv::LINE_AA);
  }
  cv::rectangle(img, area, axis, 1);
  cv::putText(img, title, {left, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.65, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, x_label, {area.x + area.width / 2 - 60, size.height - 15}, cv::FONT_HERSHEY_SIMPLEX, 0.5, axis, 1, cv::LINE_AA);
  cv::putText(img, y_label, {5, top - 8}, cv::FONT_HERSHEY_SIMPLEX, 0.5, axis, 1, cv::LINE_AA);
  for (size_t si = 0; si < series.size(); ++si) {
    const PlotSeries& s = series[si];
    cv::Point prev;
    bool have_prev = false;
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.y[i])) {
        have_prev = false;
        continue;
      }
      const cv::Point p = to_px(s.x[i], s.y[i]);
      if (have_prev && (!s.dashed || i % 2 == 0)) cv::line(img, prev, p, s.colour, 2, cv::LINE_AA);
      if (s.x.size() <= 20) cv::circle(img, p, 3, s.colour, cv::FILLED, cv::LINE_AA);
      prev = p;
      have_prev = true;
    }
    const cv::Point lg(area.x + area.width + 15, top + 20 + 22 * static_cast<int>(si));
    cv::line(img, lg, lg + cv::Point(25, 0), s.colour, 2, cv::LINE_AA);
    cv::putText(img, s.name, lg + cv::Point(32, 5), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  return img;
}

}  // namespace lapose
