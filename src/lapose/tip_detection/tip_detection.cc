#include "lapose/tip_detection/tip_detection.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "lapose/util/error.h"
#include "lapose/util/image.h"

namespace lapose {

void TipDetectionOptions::Check() const {
  if (!(search_behind_px > 0 && search_ahead_px > 0)) throw InputError("tip: search ranges must be positive");
  if (!(band_fraction > 0 && band_fraction <= 1)) throw InputError("tip.band_fraction must be in (0, 1]");
  if (!(step_half_px >= 1 && step_half_px <= 20)) throw InputError("tip.step_half_px must be in [1, 20]");
  if (!(min_contrast >= 0)) throw InputError("tip.min_contrast must be >= 0");
}

TipDetector::TipDetector(const TipDetectionOptions& options) : o_(options) { o_.Check(); }

TipDetectionResult TipDetector::Process(const cv::Mat& grey, const ImageSegment& left, const ImageSegment& right) const {
  TipDetectionResult out;
  if (grey.empty() || grey.type() != CV_8U) throw std::invalid_argument("TipDetector: expected a grey CV_8U image");
  const cv::Point2d mt = 0.5 * (left.tip_px + right.tip_px), mb = 0.5 * (left.base_px + right.base_px);
  const double len = cv::norm(mt - mb);
  if (len < 1) {
    out.reason = "degenerate midline";
    return out;
  }
  const cv::Point2d u = (mt - mb) * (1.0 / len);  // toward the tip
  const cv::Point2d v(-u.y, u.x);
  // Half-width of the shaft at a station, from the two edge lines.
  auto half_width = [&](const cv::Point2d& c) {
    auto dist = [&](const ImageSegment& s) {
      const cv::Point2d d = s.base_px - s.tip_px;
      return std::abs((c - s.tip_px).cross(d)) / cv::norm(d);
    };
    return 0.5 * (dist(left) + dist(right));
  };
  const double step = 0.25;
  const int n = static_cast<int>((o_.search_behind_px + o_.search_ahead_px) / step) + 1;
  std::vector<double> prof(n, -1);
  std::vector<float> across;
  for (int i = 0; i < n; ++i) {
    const cv::Point2d c = mt + (-o_.search_behind_px + i * step) * u;
    const double hw = o_.band_fraction * half_width(c);
    across.clear();
    for (double o = -hw; o <= hw + 1e-9; o += 1.0) {
      const cv::Point2d q = c + o * v;
      if (q.x < 0 || q.y < 0 || q.x > grey.cols - 2 || q.y > grey.rows - 2) continue;
      across.push_back(SampleGrey(grey, q));
    }
    if (across.size() < 3) continue;
    std::nth_element(across.begin(), across.begin() + across.size() / 2, across.end());
    prof[i] = across[across.size() / 2];
  }
  // Step response: mean over the next box minus mean over the previous box.
  const int h = static_cast<int>(o_.step_half_px / step);
  std::vector<double> resp(n, -1e9);
  int best = -1;
  for (int i = h; i + h < n; ++i) {
    double a = 0, b = 0;
    bool valid = true;
    for (int k = 1; k <= h && valid; ++k) {
      valid = prof[i - k] >= 0 && prof[i + k] >= 0;
      a += prof[i - k];
      b += prof[i + k];
    }
    if (!valid) continue;
    resp[i] = (b - a) / h;
    if (best < 0 || resp[i] > resp[best]) best = i;
  }
  if (best < 0) {
    out.reason = "midline leaves the image (tool cut off by the border?)";
    return out;
  }
  out.contrast = resp[best];
  if (resp[best] < o_.min_contrast) {
    out.reason = "no shaft/head junction along the midline (contrast " + std::to_string(resp[best]) + ")";
    return out;
  }
  double off = 0;
  if (best > 0 && best + 1 < n && resp[best - 1] > -1e8 && resp[best + 1] > -1e8) {
    const double den = resp[best - 1] - 2 * resp[best] + resp[best + 1];
    if (den < 0) off = 0.5 * (resp[best - 1] - resp[best + 1]) / den;
  }
  out.junction_px = mt + (-o_.search_behind_px + (best + off) * step) * u;
  // The step's centre sits half a sample past the last dark sample.
  out.ok = true;
  return out;
}

}  // namespace lapose
