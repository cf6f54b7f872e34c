// Small line charts drawn with OpenCV (no plotting library in Debian's C++
// set that we already depend on): the sweep's error and time curves and the
// trajectory plot of `lapose eval`.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace lapose {

struct PlotSeries {
  std::string name;
  std::vector<double> x, y;  // NaN y values are gaps
  cv::Scalar colour;
  bool dashed = false;
};

// A chart of size `size` with axes, ticks, labels and a legend.
cv::Mat LinePlot(const std::string& title, const std::string& x_label, const std::string& y_label,
                 const std::vector<PlotSeries>& series, cv::Size size = cv::Size(900, 520));

// Distinct colours for series i = 0, 1, ...
cv::Scalar PlotColour(int i);

}  // namespace lapose
