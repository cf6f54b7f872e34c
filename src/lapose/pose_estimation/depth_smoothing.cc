#include "lapose/pose_estimation/depth_smoothing.h"

#include <algorithm>
#include <cmath>

#include "lapose/util/error.h"

namespace lapose {

void DepthSmoothingOptions::Check() const {
  if (!(half_window_s >= 0 && half_window_s <= 5))
    throw InputError("smooth-depth half window must be in [0, 5] s (0: off; 0.1 s averages 10 fps video over 3 frames)");
  if (!(max_step_mm > 0)) throw InputError("smooth-depth max_step_mm must be > 0 (mm)");
}

Eigen::Vector3d SmoothedTip(const std::deque<DepthSample>& s, size_t i, const DepthSmoothingOptions& o) {
  const DepthSample& c = s.at(i);
  if (o.half_window_s <= 0 || !c.measured) return c.tip_in_cam_mm;
  const double dist = c.tip_in_cam_mm.norm();
  if (!(dist > 0)) return c.tip_in_cam_mm;
  // The measured neighbours on one side, nearest first, until the window's
  // edge, a frame without a measured pose or a jump: so that the same count
  // a side is the same time a side (frames are evenly spaced), and steady
  // motion leaves no lag.
  constexpr double kEps = 1e-6;  // frame times are multiples of 1/fps, rounded
  auto side = [&](int dir) {
    std::vector<double> d;
    const Eigen::Vector3d* last = &c.tip_in_cam_mm;
    for (long j = static_cast<long>(i) + dir; j >= 0 && j < static_cast<long>(s.size()); j += dir) {
      if (std::abs(s[j].time_s - c.time_s) > o.half_window_s + kEps || s[j].segment != c.segment) break;
      if (!s[j].measured) break;
      if ((s[j].tip_in_cam_mm - *last).norm() > o.max_step_mm) break;
      last = &s[j].tip_in_cam_mm;
      d.push_back(s[j].tip_in_cam_mm.norm());
    }
    return d;
  };
  const std::vector<double> before = side(-1), after = side(+1);
  const size_t k = std::min(before.size(), after.size());
  if (k == 0) return c.tip_in_cam_mm;
  double sum = dist;
  for (size_t j = 0; j < k; ++j) sum += before[j] + after[j];
  return c.tip_in_cam_mm * (sum / (2 * k + 1) / dist);
}

std::vector<Eigen::Vector3d> SmoothDepths(const std::vector<DepthSample>& samples, const DepthSmoothingOptions& o) {
  const std::deque<DepthSample> s(samples.begin(), samples.end());
  std::vector<Eigen::Vector3d> out(s.size());
  for (size_t i = 0; i < s.size(); ++i) out[i] = SmoothedTip(s, i, o);
  return out;
}

}  // namespace lapose
