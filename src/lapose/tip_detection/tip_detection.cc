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
  if (!(rim_gamma >= 0.5 && rim_gamma <= 4)) throw InputError("tip.rim_gamma must be in [0.5, 4] (2.2 for sRGB-like video)");
  if (!(rim_step_half_px >= 0.5 && rim_step_half_px <= 10)) throw InputError("tip.rim_step_half_px must be in [0.5, 10]");
  if (!(rim_min_columns >= 3)) throw InputError("tip.rim_min_columns must be >= 3");
}

TipDetector::TipDetector(const TipDetectionOptions& options) : o_(options) {
  o_.Check();
  LinearLightLut(o_.rim_gamma, lut_);
}

bool TipDetector::FitRim(const cv::Mat& grey, const cv::Point2d& mt, const cv::Point2d& u, double t0,
                         double half_width_px, double* t_mid) const {
  const cv::Point2d v(-u.y, u.x);
  const double w = half_width_px;
  if (!(w >= 3)) return false;
  // The arc at the band's edge lies up to 1 - sqrt(1 - band^2) half-widths
  // (0.2 for the default band of 0.6) behind its midline point, and the first
  // answer between the two: a window that much + 0.1 half-widths + 4 px
  // either side holds every column's step.
  const double band = std::min(0.99, o_.band_fraction);
  const double step = 0.25, reach = (1.0 - std::sqrt(1.0 - band * band) + 0.1) * w + 4;
  const int n = static_cast<int>(2 * reach / step) + 1, h = std::max(1, static_cast<int>(o_.rim_step_half_px / step));
  const double o_max = o_.band_fraction * w, o_step = std::max(1.0, 2 * o_max / 64);
  struct Column {
    double o, t, rise;
    double g = 0;  // the arc's shape at o: 1 - sqrt(1 - (o/w)^2)
  };
  std::vector<Column> cols;
  std::vector<float> prof(n);
  std::vector<double> rise(n, 0);
  const auto inside = [&](const cv::Point2d& q) {
    return q.x >= 0 && q.y >= 0 && q.x <= grey.cols - 2 && q.y <= grey.rows - 2;
  };
  for (double o = -o_max; o <= o_max + 1e-9; o += o_step) {
    const cv::Point2d c0 = mt + (t0 - reach) * u + o * v, c1 = mt + (t0 + reach) * u + o * v;
    if (!inside(c0) || !inside(c1)) continue;
    for (int i = 0; i < n; ++i) prof[i] = SampleGreyLut(grey, c0 + (i * step) * u, lut_);
    // Rise toward the tip: the next box's mean minus the previous box's.
    int best = -1;
    double best_rise = 0;
    for (int i = h; i + h < n; ++i) {
      double a = 0, b = 0;
      for (int k = 1; k <= h; ++k) {
        a += prof[i - k];
        b += prof[i + k];
      }
      rise[i] = (b - a) / h;
      if (best < 0 || rise[i] > best_rise) {
        best = i;
        best_rise = rise[i];
      }
    }
    if (best <= h || best + h + 1 >= n || !(best_rise > 0)) continue;  // no step, or at the window's end
    const double off = ParabolaPeakOffset(rise[best - 1], best_rise, rise[best + 1]);
    cols.push_back({o, t0 - reach + (best + off) * step, best_rise});
  }
  if (static_cast<int>(cols.size()) < o_.rim_min_columns) return false;
  // Columns without a clear step (a highlight, the specular stripe's own edge)
  // are left out: a rise under 40 % of the clearest column's.
  double max_rise = 0;
  for (const Column& c : cols) max_rise = std::max(max_rise, c.rise);
  std::vector<Column> kept;
  for (Column c : cols) {
    if (c.rise < 0.4 * max_rise) continue;
    const double r = std::min(0.99, std::abs(c.o) / w);
    c.g = 1.0 - std::sqrt(1.0 - r * r);
    kept.push_back(c);
  }
  if (static_cast<int>(kept.size()) < o_.rim_min_columns) return false;
  // t = t_mid - c g(o) + e o, fitted by iteratively reweighted least squares
  // with Huber weights (0.5 px): a column caught by a highlight barely counts.
  cv::Vec3d x(t0, 0, 0);
  std::vector<double> wt(kept.size(), 1.0);
  for (int it = 0; it < 5; ++it) {
    cv::Matx33d A = cv::Matx33d::zeros();
    cv::Vec3d bvec(0, 0, 0);
    for (size_t j = 0; j < kept.size(); ++j) {
      const cv::Vec3d f(1.0, -kept[j].g, kept[j].o);
      A += wt[j] * (f * f.t());
      bvec += wt[j] * kept[j].t * f;
    }
    if (!cv::solve(A, bvec, x, cv::DECOMP_CHOLESKY)) return false;
    for (size_t j = 0; j < kept.size(); ++j) {
      const double res = kept[j].t - (x[0] - x[1] * kept[j].g + x[2] * kept[j].o);
      wt[j] = std::abs(res) <= 0.5 ? 1.0 : 0.5 / std::abs(res);
    }
  }
  // The arc's depth is the rim's minor semi-axis: at most the half-width.
  if (!(std::abs(x[1]) <= 1.2 * w) || !(std::abs(x[0] - t0) <= std::max(3.0, 0.3 * w))) return false;
  *t_mid = x[0];
  return true;
}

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
  if (best > 0 && best + 1 < n && resp[best - 1] > -1e8 && resp[best + 1] > -1e8)
    off = ParabolaPeakOffset(resp[best - 1], resp[best], resp[best + 1]);
  const double t0 = -o_.search_behind_px + (best + off) * step;
  out.junction_px = mt + t0 * u;
  double t_mid = 0;
  if (o_.rim_fit && FitRim(grey, mt, u, t0, half_width(out.junction_px), &t_mid)) {
    out.junction_px = mt + t_mid * u;
    out.rim_fitted = true;
  }
  out.ok = true;
  return out;
}

}  // namespace lapose
