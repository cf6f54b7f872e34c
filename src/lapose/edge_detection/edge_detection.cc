#include "lapose/edge_detection/edge_detection.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <tuple>
#include <utility>
#include <opencv2/imgproc.hpp>

#include "lapose/util/error.h"
#include "lapose/util/image.h"

namespace lapose {
namespace {

constexpr double kDeg = M_PI / 180.0;

struct Segment {
  cv::Point2d tip, base;
};

// The search geometry shared by both implementations (Algorithm 1, lines 1-5).
struct SearchSets {
  double theta_initial = 0;          // rad
  std::vector<double> thetas;        // S_θ-Tip (rad)
  std::vector<cv::Point2d> tips[2];  // S_X-Left, S_X-Right
  double length = 0;                 // segment length (px)
  cv::Point2d line_point;            // a point of the best-fit line (the points' centroid)
  cv::Point2d perp;                  // (cos(θ+90°), sin(θ+90°))
};

// getBestFitLineSlope: total least squares through the points, oriented from
// point 1 toward the last point; a point on it and its unit direction.
void PointsLine(const std::vector<cv::Point2d>& pts, cv::Point2d* point, cv::Point2d* dir) {
  cv::Vec4f line;
  std::vector<cv::Point2f> pf(pts.begin(), pts.end());
  cv::fitLine(pf, line, cv::DIST_L2, 0, 0.01, 0.01);
  *dir = {line[0], line[1]};
  if (dir->dot(pts.back() - pts.front()) < 0) *dir = -*dir;
  *point = {line[2], line[3]};
}

SearchSets MakeSets(const std::vector<cv::Point2d>& pts, const EdgeSearchOptions& o) {
  SearchSets s;
  cv::Point2d d;
  PointsLine(pts, &s.line_point, &d);
  s.theta_initial = std::atan2(d.y, d.x);
  s.length = (pts.back() - pts.front()).dot(d);
  const int n_theta = static_cast<int>(std::ceil(o.theta_rotate_deg / o.theta_rotate_step_deg - 1e-9));
  for (int k = 0; k <= n_theta; ++k)
    s.thetas.push_back(s.theta_initial + (-0.5 * o.theta_rotate_deg + k * o.theta_rotate_step_deg) * kDeg);
  s.perp = {std::cos(s.theta_initial + M_PI / 2), std::sin(s.theta_initial + M_PI / 2)};
  const int n_shift = static_cast<int>(std::ceil(o.lambda_shift_px / o.lambda_shift_step_px - 1e-9));
  for (int k = 0; k <= n_shift; ++k) {
    s.tips[0].push_back(pts.front() - k * o.lambda_shift_step_px * s.perp);
    s.tips[1].push_back(pts.front() + k * o.lambda_shift_step_px * s.perp);
  }
  return s;
}

// getBestFitLine(S, 5): the mean of the best five segments' tips and bases
// (the least-squares line through their end points, kept as a segment).
ImageSegment BestFit(const std::vector<Segment>& segs, const std::vector<double>& score, double* best) {
  std::vector<int> idx(segs.size());
  std::iota(idx.begin(), idx.end(), 0);
  // Stable: equal scores keep the search order, identically in both implementations.
  std::stable_sort(idx.begin(), idx.end(), [&](int a, int b) { return score[a] > score[b]; });
  ImageSegment out;
  const int n = std::min<int>(5, static_cast<int>(idx.size()));
  for (int i = 0; i < n; ++i) {
    out.tip_px += segs[idx[i]].tip * (1.0 / n);
    out.base_px += segs[idx[i]].base * (1.0 / n);
  }
  *best = n > 0 ? score[idx[0]] : 0.0;
  return out;
}

// The weight and window loops of getIntensity, shared so that both
// implementations add the same terms in the same order.
inline double IdwSum(const cv::Mat& e, double x, double y, bool sparse) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  double num = 0, den = 0;
  for (int j = y0 - 4; j <= y0 + 5; ++j) {
    if (j < 0 || j >= e.rows) continue;  // outside F': weight 0
    const uint8_t* row = e.ptr<uint8_t>(j);
    for (int i = x0 - 4; i <= x0 + 5; ++i) {
      if (i < 0 || i >= e.cols) continue;
      const double dx = x - i, dy = y - j;
      const double dist = std::sqrt(dx * dx + dy * dy);
      if (dist == 0.0) continue;  // the sample's own pixel: weight 0
      const double w = 1.0 / dist;
      if (!sparse || row[i]) num += w * (row[i] ? 1.0 : 0.0);
      den += w;
    }
  }
  return den > 0 ? num / den : 0.0;
}

// F' without the edge pixels whose gradient points toward the points' line.
cv::Mat PolarityFilteredImpl(const cv::Mat& edges, const cv::Mat& grey, const SearchSets& s) {
  cv::Mat out = cv::Mat::zeros(edges.size(), CV_8U);
  // Only the area the search can reach: X1 ± λ plus the segment length.
  std::vector<cv::Point2f> corners;
  for (int side = 0; side < 2; ++side)
    for (const cv::Point2d& t : {s.tips[side].front(), s.tips[side].back()})
      for (double th : {s.thetas.front(), s.thetas.back()}) {
        corners.emplace_back(t);
        corners.emplace_back(t + s.length * cv::Point2d(std::cos(th), std::sin(th)));
      }
  const cv::Rect box = (cv::boundingRect(corners) + cv::Size(12, 12) - cv::Point(6, 6)) & cv::Rect(0, 0, edges.cols, edges.rows);
  if (box.area() == 0) return out;
  cv::Mat gx, gy;
  cv::Sobel(grey(box), gx, CV_32F, 1, 0, 3);
  cv::Sobel(grey(box), gy, CV_32F, 0, 1, 3);
  for (int y = 0; y < box.height; ++y) {
    const uint8_t* e = edges.ptr<uint8_t>(box.y + y) + box.x;
    uint8_t* o = out.ptr<uint8_t>(box.y + y) + box.x;
    for (int x = 0; x < box.width; ++x) {
      if (!e[x]) continue;
      const cv::Point2d p(box.x + x, box.y + y);
      const double side = (p - s.line_point).dot(s.perp);  // < 0 left, > 0 right
      const double g = gx.at<float>(y, x) * s.perp.x + gy.at<float>(y, x) * s.perp.y;
      if ((side < 0 && g < 0) || (side > 0 && g > 0)) o[x] = e[x];  // brighter outward
    }
  }
  return out;
}

// kMap (see the header). Fills segs/score in the same order as the others.
void ScoreByMap(const cv::Mat& e, const SearchSets& s, const EdgeSearchOptions& o, std::vector<Segment>* segs,
                std::vector<double>* score) {
  const double lam = o.lambda_shift_step_px;
  const int n_shift = static_cast<int>(s.tips[0].size());
  const double L = s.length;
  const int m = static_cast<int>(std::ceil(L));  // samples 0..m along every segment
  const cv::Point2d u0(std::cos(s.theta_initial), std::sin(s.theta_initial));
  const cv::Point2d x1 = s.tips[0].front();
  double max_sin = 0;
  for (double th : s.thetas) max_sin = std::max(max_sin, std::abs(std::sin(th - s.theta_initial)));
  // Search frame: a along u0 (0..m), b across (perp), covering every sample.
  const double b_reach = (n_shift - 1) * lam + m * max_sin + 2;
  const int b_min = static_cast<int>(std::floor(-b_reach)), nb = static_cast<int>(std::ceil(2 * b_reach)) + 2;
  const int na = m + 3;
  // Pixel box of the frame in the image, plus the formula's window.
  std::vector<cv::Point2f> corners;
  for (int ia : {-1, na}) for (int ib : {b_min, b_min + nb})
    corners.emplace_back(x1 + ia * u0 + static_cast<double>(ib) * s.perp);
  const cv::Rect img_rect(0, 0, e.cols, e.rows);
  const cv::Rect box = (cv::boundingRect(corners) + cv::Size(4, 4) - cv::Point(2, 2)) & img_rect;
  cv::Mat intensity(box.size(), CV_32F, cv::Scalar(0));
  if (box.area() > 0) {
    // Numerator: splat 1/|p − q| from each edge pixel q to the centres p whose
    // window (⌊p⌋−4..⌊p⌋+5) holds q, i.e. p − q in [−5, 4]².
    cv::Mat num(box.size(), CV_32F, cv::Scalar(0));
    float kern[10][10];
    for (int dy = -5; dy <= 4; ++dy)
      for (int dx = -5; dx <= 4; ++dx) kern[dy + 5][dx + 5] = (dx || dy) ? 1.0f / std::sqrt(float(dx * dx + dy * dy)) : 0.0f;
    const cv::Rect src = (box + cv::Size(10, 10) - cv::Point(5, 5)) & img_rect;
    for (int y = src.y; y < src.y + src.height; ++y) {
      const uint8_t* row = e.ptr<uint8_t>(y);
      for (int x = src.x; x < src.x + src.width; ++x) {
        if (!row[x]) continue;
        // The window's columns clipped to the box once, so that the inner
        // loop is a plain run of adds (vectorised).
        const int dx0 = std::max(-5, box.x - x), dx1 = std::min(4, box.x + box.width - 1 - x);
        for (int dy = -5; dy <= 4; ++dy) {
          const int py = y + dy - box.y;
          if (py < 0 || py >= box.height) continue;
          float* nrow = num.ptr<float>(py) + (x - box.x);
          const float* krow = kern[dy + 5] + 5;
          for (int dx = dx0; dx <= dx1; ++dx) nrow[dx] += krow[dx];
        }
      }
    }
    // Denominator: the same weights over the in-image part of the window.
    float interior = 0;
    for (auto& r : kern) for (float w : r) interior += w;
    // Windows that reach past the image border have a smaller denominator;
    // the rest share `interior` (a plain row loop: vectorised, the same
    // divisions as one by one).
    auto border_den = [&](int x, int y) {
      float den = 0;
      for (int j = y - 4; j <= y + 5; ++j)
        for (int i = x - 4; i <= x + 5; ++i)
          if (j >= 0 && j < e.rows && i >= 0 && i < e.cols) den += kern[y - j + 5][x - i + 5];
      return den;
    };
    for (int py = 0; py < box.height; ++py) {
      const int y = py + box.y;
      const float* nrow = num.ptr<float>(py);
      float* irow = intensity.ptr<float>(py);
      const bool row_inside = y - 4 >= 0 && y + 5 < e.rows;
      // Columns [x_lo, x_hi) of this row whose window lies inside the image.
      const int x_lo = row_inside ? std::clamp(4 - box.x, 0, box.width) : box.width;
      const int x_hi = row_inside ? std::clamp(e.cols - 5 - box.x, x_lo, box.width) : box.width;
      for (int px = x_lo; px < x_hi; ++px) irow[px] = nrow[px] / interior;
      for (int px = 0; px < box.width; ++px) {
        if (px >= x_lo && px < x_hi) {
          px = x_hi - 1;
          continue;
        }
        const float den = border_den(px + box.x, y);
        irow[px] = den > 0 ? nrow[px] / den : 0.0f;
      }
    }
  }
  // Resample into the search frame: R(a, b) = intensity at x1 + a·u0 + (b_min + b)·perp.
  cv::Mat R;
  const cv::Point2d o0 = x1 + static_cast<double>(b_min) * s.perp - cv::Point2d(box.x, box.y);
  const cv::Matx23d to_src(s.perp.x, u0.x, o0.x, s.perp.y, u0.y, o0.y);
  cv::warpAffine(intensity, R, to_src, cv::Size(nb, na), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT, 0);
  // Scores: for each tilt, sum over samples j the bilinear value at
  // (a_j, c_j ± k·λ) for all shifts k at once.
  for (int side = 0; side < 2; ++side) {
    segs[side].clear();
    score[side].clear();
  }
  const bool integral_step = std::abs(lam - std::round(lam)) < 1e-12;
  // Per-tilt accumulators in float: sums of at most a few thousand values in 0..1.
  std::vector<std::vector<float>> by_theta[2];
  for (int side = 0; side < 2; ++side) by_theta[side].assign(s.thetas.size(), std::vector<float>(n_shift, 0.0f));
  std::vector<std::vector<float>> rev(s.thetas.size(), std::vector<float>(n_shift, 0.0f));  // left side, reversed
  for (size_t ti = 0; ti < s.thetas.size(); ++ti) {
    const cv::Point2d ud(std::cos(s.thetas[ti]), std::sin(s.thetas[ti]));
    // Segment direction in the search frame.
    const double ca = ud.dot(u0), cb = ud.dot(s.perp);
    for (int side = 0; side < 2; ++side) {
      std::vector<float>& out = by_theta[side][ti];
      const double sign = side == 0 ? -1.0 : 1.0;
      for (int j = 0; j <= m; ++j) {
        const double a = j * ca, b0 = j * cb - b_min;
        const int ia = static_cast<int>(std::floor(a));
        const float fa = static_cast<float>(a - ia);
        if (ia < 0 || ia + 1 >= R.rows) continue;
        const float* r0 = R.ptr<float>(ia);
        const float* r1 = R.ptr<float>(ia + 1);
        if (integral_step) {
          const int step = static_cast<int>(std::lround(lam)) * static_cast<int>(sign);
          const int ib = static_cast<int>(std::floor(b0));
          const float fb = static_cast<float>(b0 - ib);
          const float w00 = (1 - fa) * (1 - fb), w01 = (1 - fa) * fb, w10 = fa * (1 - fb), w11 = fa * fb;
          // Shifts whose column stays inside R (the frame was sized for all of them).
          int k0 = 0, k1 = n_shift;
          while (k0 < k1 && (ib + step * k0 < 0 || ib + step * k0 + 1 >= R.cols)) ++k0;
          while (k1 > k0 && (ib + step * (k1 - 1) < 0 || ib + step * (k1 - 1) + 1 >= R.cols)) --k1;
          if (step == 1 || step == -1) {
            // Columns in increasing order for both sides, so that the loop
            // vectorises: the left side (step −1) accumulates into `rev`,
            // indexed n_shift − 1 − k, and is turned around at the end.
            float* acc = step == 1 ? out.data() : rev[ti].data();
            const int first = step == 1 ? k0 : n_shift - k1, last = step == 1 ? k1 : n_shift - k0;
            const int c0 = step == 1 ? ib : ib - (n_shift - 1);
            const float* a0 = r0 + c0;
            const float* a1 = r1 + c0;
            for (int kk = first; kk < last; ++kk)
              acc[kk] += w00 * a0[kk] + w01 * a0[kk + 1] + w10 * a1[kk] + w11 * a1[kk + 1];
            continue;
          }
          float* acc = out.data();
          for (int k = k0; k < k1; ++k) {
            const int c = ib + step * k;
            acc[k] += w00 * r0[c] + w01 * r0[c + 1] + w10 * r1[c] + w11 * r1[c + 1];
          }
        } else {
          for (int k = 0; k < n_shift; ++k) {
            const double bk = b0 + sign * k * lam;
            const int c = static_cast<int>(std::floor(bk));
            const float fb = static_cast<float>(bk - c);
            if (c < 0 || c + 1 >= R.cols) continue;
            out[k] += (1 - fa) * ((1 - fb) * r0[c] + fb * r0[c + 1]) + fa * ((1 - fb) * r1[c] + fb * r1[c + 1]);
          }
        }
      }
    }
  }
  for (size_t ti = 0; ti < s.thetas.size(); ++ti)
    for (int k = 0; k < n_shift; ++k) by_theta[0][ti][k] += rev[ti][n_shift - 1 - k];
  // Same order as the other implementations: side, shift, tilt.
  for (int side = 0; side < 2; ++side) {
    for (int k = 0; k < n_shift; ++k) {
      for (size_t ti = 0; ti < s.thetas.size(); ++ti) {
        const cv::Point2d& x_tip = s.tips[side][k];
        segs[side].push_back({x_tip, x_tip + L * cv::Point2d(std::cos(s.thetas[ti]), std::sin(s.thetas[ti]))});
        score[side].push_back(by_theta[side][ti][k] / (m + 1));
      }
    }
  }
}

}  // namespace

double EdgeIntensity(const cv::Mat& edges, const cv::Point2d& x) { return IdwSum(edges, x.x, x.y, false); }

void EdgeSearchOptions::Check() const {
  if (!(theta_rotate_deg >= 0 && theta_rotate_deg <= 90)) throw InputError("edges.theta_rotate_deg must be in [0, 90]");
  if (!(theta_rotate_step_deg > 0)) throw InputError("edges.theta_rotate_step_deg must be positive");
  if (!(lambda_shift_px > 0 && lambda_shift_step_px > 0))
    throw InputError("edges.lambda_shift_px and lambda_shift_step_px must be positive");
  if (!(min_length_px >= 2)) throw InputError("edges.min_length_px must be at least 2 (px)");
  if (!(min_score > 0 && min_score < 1))
    throw InputError("edges.min_score must be in (0, 1) (a fraction of full edge intensity; 0.02 by default)");
  if (theta_rotate_deg / theta_rotate_step_deg > 2000 || lambda_shift_px / lambda_shift_step_px > 2000)
    throw InputError("edges: the search grid is too fine (over 2000 steps)");
  if (!(refine_band_px > 0.5 && refine_band_px < 20 && refine_band_mirrored_px > 0.5 && refine_band_mirrored_px < 20))
    throw InputError("edges.refine_band_px and refine_band_mirrored_px must be in (0.5, 20)");
  if (!(ramp_foot_min_rise >= 0 && ramp_foot_min_inward_px >= 1 && ramp_foot_max_inward_px > ramp_foot_min_inward_px &&
        ramp_foot_max_inward_px <= 40 && ramp_foot_offset_px >= 0 && ramp_foot_offset_px < ramp_foot_min_inward_px &&
        ramp_foot_min_centring_px >= 0))
    throw InputError(
        "edges.ramp_foot_*: need min_rise >= 0 (grey levels; 0: off), 1 <= min_inward_px < max_inward_px <= 40, "
        "0 <= offset_px < min_inward_px and min_centring_px >= 0 (px)");
  if (!(refine_gamma >= 1 && refine_gamma <= 3))
    throw InputError("edges.refine_gamma must be in [1, 3] (1: grey levels as they are; 2.2: sRGB video)");
  if (!(pair_base_asymmetry_weight >= 0 && pair_base_asymmetry_weight <= 1))
    throw InputError("edges.pair_base_asymmetry_weight must be in [0, 1] (1: both ends alike)");
  if (!(refine_min_relative_step > 0 && refine_min_relative_step <= 1))
    throw InputError("edges.refine_min_relative_step must be in (0, 1]");
}

EdgeDetector::EdgeDetector(const EdgeSearchOptions& options) : o_(options) {
  o_.Check();
  // Grey level -> linear light (×255): optics and motion blur act on light,
  // so a blurred step is symmetric, with its steepest point on the true
  // outline, only in linear values; in gamma-encoded grey levels the
  // steepest point moves toward the darker side (a dark shaft then looks
  // about 0.35 px narrower on the benchmark, 1 % in depth).
  LinearLightLut(o_.refine_gamma, to_linear_.data());
}

namespace {
// The strongest step across a line at `centre`, as an offset along `outward`
// (px), or NaN when there is none. The grey profile over ±band_px at 0.25 px
// steps chooses it: the largest local maximum of the change over 1 px that
// is at least `min_relative` × the profile's largest and over 5 grey levels
// (grey levels keep dark edges above the noise). With `to_linear`, the
// steepest change of lut[grey] within ±1 px of it then places it, by a
// parabola through the peak; without, the grey profile's peak does.
double FindStep(const cv::Mat& grey, const cv::Point2d& centre, const cv::Point2d& outward, double band_px,
                float min_relative, const float* to_linear) {
  constexpr double kStep = 0.25;
  constexpr int kMax = 161;  // band_px < 20 (Check)
  const int nprof = std::min(kMax, static_cast<int>(2 * band_px / kStep) + 1);
  float prof[kMax], lin[kMax], dd[kMax] = {0}, dl[kMax] = {0};
  for (int i = 0; i < nprof; ++i) {
    const cv::Point2d q = centre + (-band_px + i * kStep) * outward;
    if (q.x < 1 || q.y < 1 || q.x >= grey.cols - 2 || q.y >= grey.rows - 2) return std::nan("");
    prof[i] = SampleGrey(grey, q);
    if (to_linear) lin[i] = SampleGreyLut(grey, q, to_linear);
  }
  float max_d = 4.0f;  // grey levels over 1 px: ignore flat profiles
  for (int i = 2; i + 2 < nprof; ++i) {
    dd[i] = std::abs(prof[i + 2] - prof[i - 2]);
    max_d = std::max(max_d, dd[i]);
  }
  int best = -1;
  for (int i = 3; i + 3 < nprof; ++i) {
    const float d = dd[i];
    if (d < dd[i - 1] || d < dd[i + 1] || d < min_relative * max_d || d <= 5.0f) continue;
    if (best < 0 || d > dd[best]) best = i;
  }
  if (best < 0) return std::nan("");
  const float* peak_of = dd;
  if (to_linear) {
    for (int i = std::max(2, best - 6); i <= std::min(nprof - 3, best + 6); ++i) dl[i] = std::abs(lin[i + 2] - lin[i - 2]);
    const int from = best;
    for (int i = std::max(3, from - 4); i <= std::min(nprof - 4, from + 4); ++i)
      if (dl[i] > dl[best]) best = i;
    peak_of = dl;
  }
  return -band_px + (best + ParabolaPeakOffset(peak_of[best - 1], peak_of[best], peak_of[best + 1])) * kStep;
}

// A pair (left tip, left base, right tip, right base) narrower than
// `min_width_px` at its middle (the mean of its two ends' widths), measured
// across the line through `line_point` with unit normal `perp` (left side
// negative, right positive). At the middle, not at the narrower end: both
// bounds are averages along the shaft (the points' mean spacing, the mask's
// median width), and a shaft tilted away from the scope is a fifth narrower
// at its tip than in the middle. Held at the narrower end, the bound refused
// true pairs wherever the mask came out wide (it bleeds by up to a third on
// a dark floor): the search then took a pair on clutter 12-45 px outside
// both sides, 40-75 mm off in depth (benchmark, replicate sets). The
// narrower end must still reach 0.8 of the bound: a true pair's two ends
// differ by at most 1.5× in width (the base at two thirds of the tip's
// depth), so its narrower end is at least 0.8 of its mean, while a stripe
// edge paired with a steeply diverging line is not. Sides that cross
// (negative width at an end) count as narrower always.
// A pair's widths at its tip and base ends (left tip, left base, right tip,
// right base), across the line through `line_point` with unit normal `perp`;
// negative where the sides cross.
std::pair<double, double> EndWidthsPx(const cv::Point2d& lt, const cv::Point2d& lb, const cv::Point2d& rt,
                                      const cv::Point2d& rb, const cv::Point2d& line_point, const cv::Point2d& perp) {
  auto offset = [&](const cv::Point2d& q) { return (q - line_point).dot(perp); };
  return {offset(rt) - offset(lt), offset(rb) - offset(lb)};
}

bool NarrowerThan(const cv::Point2d& lt, const cv::Point2d& lb, const cv::Point2d& rt, const cv::Point2d& rb,
                  const cv::Point2d& line_point, const cv::Point2d& perp, double min_width_px) {
  const auto [tip_px, base_px] = EndWidthsPx(lt, lb, rt, rb, line_point, perp);
  const double bound_px = std::max(min_width_px, 0.0);  // >= 0: crossing sides fail the first test
  return std::min(tip_px, base_px) < 0.8 * bound_px || 0.5 * (tip_px + base_px) < bound_px;
}

// `e` reflected about the line through `line_point` with unit normal `perp`.
ImageSegment MirrorAbout(const cv::Point2d& line_point, const cv::Point2d& perp, const ImageSegment& e) {
  auto m = [&](const cv::Point2d& q) { return q - 2.0 * (q - line_point).dot(perp) * perp; };
  return {m(e.tip_px), m(e.base_px)};
}
}  // namespace

EdgeSearchResult EdgeDetector::Process(const cv::Mat& edges, const std::vector<cv::Point2d>& pts, const cv::Mat& grey,
                                       double min_width_px) const {
  EdgeSearchResult out;
  if (edges.empty() || edges.type() != CV_8U) throw std::invalid_argument("EdgeDetector: F' must be CV_8U");
  if (pts.size() < 2) {
    out.reason = "fewer than two shaft points";
    return out;
  }
  const SearchSets s = MakeSets(pts, o_);
  if (!(s.length >= o_.min_length_px)) {
    out.reason = "shaft points span less than min_length_px";
    return out;
  }
  const cv::Mat filtered = o_.polarity_filter && !grey.empty() ? PolarityFilteredImpl(edges, grey, s) : cv::Mat();
  const cv::Mat& f_prime = filtered.empty() ? edges : filtered;
  std::vector<Segment> segs[2];
  std::vector<double> score[2];
  if (o_.impl == EdgeSearchImpl::kLiteral) {
    // Lines 6-11: every (X_tip, θ) pair, its base point, length and samples.
    std::vector<Segment> s_line_segments;
    std::vector<double> s_n_samples;
    std::vector<cv::Point2d> s_x_samples;
    std::vector<int> sample_count;
    for (int side = 0; side < 2; ++side) {
      for (const cv::Point2d& x_tip : s.tips[side]) {
        for (double theta : s.thetas) {
          const cv::Point2d x_base = x_tip + s.length * cv::Point2d(std::cos(theta), std::sin(theta));
          s_line_segments.push_back({x_tip, x_base});
          const double n = std::hypot(x_tip.x - x_base.x, x_tip.y - x_base.y);
          s_n_samples.push_back(n);
          const cv::Point2d u = (x_base - x_tip) * (1.0 / n);
          const int m = static_cast<int>(std::ceil(n));
          for (int k = 0; k <= m; ++k) s_x_samples.push_back(x_tip + k * u);
          sample_count.push_back(m + 1);
        }
      }
    }
    // Lines 12-14: the intensity of every sample.
    std::vector<double> s_x_intensity(s_x_samples.size());
    for (size_t i = 0; i < s_x_samples.size(); ++i) s_x_intensity[i] = IdwSum(f_prime, s_x_samples[i].x, s_x_samples[i].y, false);
    // Lines 15-19: mean intensity per segment.
    std::vector<double> s_segment_intensity;
    size_t c = 0;
    for (size_t g = 0; g < s_line_segments.size(); ++g) {
      double sum = 0;
      for (int k = 0; k < sample_count[g]; ++k) sum += s_x_intensity[c + k];
      c += sample_count[g];
      s_segment_intensity.push_back(sum / sample_count[g]);
    }
    // Lines 20-22: the first half are the left side's, the second the right's.
    const size_t c_segments = s_line_segments.size() / 2;
    for (int side = 0; side < 2; ++side) {
      segs[side].assign(s_line_segments.begin() + side * c_segments, s_line_segments.begin() + (side + 1) * c_segments);
      score[side].assign(s_segment_intensity.begin() + side * c_segments,
                         s_segment_intensity.begin() + (side + 1) * c_segments);
    }
  } else if (o_.impl == EdgeSearchImpl::kMap) {
    ScoreByMap(f_prime, s, o_, segs, score);
  } else {
    // Integral image of edge presence: a window with no edge pixel scores 0.
    cv::Mat bin, integral;
    cv::threshold(f_prime, bin, 0, 1, cv::THRESH_BINARY);
    cv::integral(bin, integral, CV_32S);
    auto window_empty = [&](double x, double y) {
      const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
      const int l = std::clamp(x0 - 4, 0, f_prime.cols), r = std::clamp(x0 + 6, 0, f_prime.cols);
      const int t = std::clamp(y0 - 4, 0, f_prime.rows), b = std::clamp(y0 + 6, 0, f_prime.rows);
      if (l >= r || t >= b) return true;
      return integral.at<int>(b, r) - integral.at<int>(t, r) - integral.at<int>(b, l) + integral.at<int>(t, l) == 0;
    };
    for (int side = 0; side < 2; ++side) {
      for (const cv::Point2d& x_tip : s.tips[side]) {
        for (double theta : s.thetas) {
          const cv::Point2d x_base = x_tip + s.length * cv::Point2d(std::cos(theta), std::sin(theta));
          const double n = std::hypot(x_tip.x - x_base.x, x_tip.y - x_base.y);
          const cv::Point2d u = (x_base - x_tip) * (1.0 / n);
          const int m = static_cast<int>(std::ceil(n));
          double sum = 0;
          for (int k = 0; k <= m; ++k) {
            const cv::Point2d x = x_tip + k * u;
            sum += window_empty(x.x, x.y) ? 0.0 : IdwSum(f_prime, x.x, x.y, true);
          }
          segs[side].push_back({x_tip, x_base});
          score[side].push_back(sum / (m + 1));
        }
      }
    }
  }
  out.segments_scored = static_cast<int>(segs[0].size() + segs[1].size());
  out.left = BestFit(segs[0], score[0], &out.left_score);
  out.right = BestFit(segs[1], score[1], &out.right_score);
  // Signed distance from the points' line: left side negative, right positive.
  auto offset = [&](const cv::Point2d& q) { return (q - s.line_point).dot(s.perp); };
  auto too_narrow = [&](const cv::Point2d& lt, const cv::Point2d& lb, const cv::Point2d& rt, const cv::Point2d& rb) {
    return NarrowerThan(lt, lb, rt, rb, s.line_point, s.perp, min_width_px);
  };
  auto refuse_narrow = [&] {
    out.reason = "no edge pair at least " + std::to_string(static_cast<int>(std::lround(min_width_px))) +
                 " px wide (the narrowest the shaft can appear here)";
    out.no_wide_pair = true;
    return out;
  };
  if (o_.pair_by_symmetry && out.left_score > 0 && out.right_score > 0) {
    std::vector<int> cand[2];
    const double best[2] = {out.left_score, out.right_score};
    // Candidates: distinct edges, i.e. the shifts whose best tilt scores a
    // local maximum over the shifts (segments are ordered shift-major).
    const int n_theta = static_cast<int>(s.thetas.size());
    for (int side = 0; side < 2; ++side) {
      const int n_k = static_cast<int>(segs[side].size()) / n_theta;
      std::vector<int> arg(n_k);
      std::vector<double> prof(n_k);
      for (int k = 0; k < n_k; ++k) {
        int bt = 0;
        for (int t = 1; t < n_theta; ++t)
          if (score[side][k * n_theta + t] > score[side][k * n_theta + bt]) bt = t;
        arg[k] = k * n_theta + bt;
        prof[k] = score[side][arg[k]];
      }
      for (int k = 0; k < n_k; ++k) {
        const bool peak = (k == 0 || prof[k] >= prof[k - 1]) && (k + 1 == n_k || prof[k] > prof[k + 1]);
        if (peak && prof[k] >= std::max(o_.min_score, o_.pair_min_relative_score * best[side])) cand[side].push_back(arg[k]);
      }
      std::stable_sort(cand[side].begin(), cand[side].end(), [&](int a, int b) { return score[side][a] > score[side][b]; });
      if (cand[side].size() > 40) cand[side].resize(40);
    }
    double best_cost = 1e18;
    int bl = -1, br = -1;
    std::vector<std::tuple<double, int, int>> pairs;
    for (int l : cand[0]) {
      for (int r : cand[1]) {
        if (too_narrow(segs[0][l].tip, segs[0][l].base, segs[1][r].tip, segs[1][r].base)) continue;
        const double asym = std::abs(offset(segs[0][l].tip) + offset(segs[1][r].tip)) +
                            o_.pair_base_asymmetry_weight * std::abs(offset(segs[0][l].base) + offset(segs[1][r].base));
        const double cost = asym + o_.pair_score_weight_px * ((1 - score[0][l] / best[0]) + (1 - score[1][r] / best[1]));
        pairs.emplace_back(cost, l, r);
        if (cost < best_cost) {
          best_cost = cost;
          bl = l;
          br = r;
        }
      }
    }
    // Each side: the best five segments around the chosen one (within 2 px at both ends).
    auto around = [&](int side, int chosen_index, double* sc) {
      const Segment& chosen = segs[side][chosen_index];
      std::vector<Segment> near;
      std::vector<double> near_score;
      for (size_t i = 0; i < segs[side].size(); ++i) {
        if (cv::norm(segs[side][i].tip - chosen.tip) <= 2.0 && cv::norm(segs[side][i].base - chosen.base) <= 2.0) {
          near.push_back(segs[side][i]);
          near_score.push_back(score[side][i]);
        }
      }
      return BestFit(near, near_score, sc);
    };
    if (bl >= 0) {
      out.left = around(0, bl, &out.left_score);
      out.right = around(1, br, &out.right_score);
    } else if (min_width_px > 0 && !cand[0].empty() && !cand[1].empty()) {
      // Every candidate pair is narrower than the shaft can appear: the edges
      // found are the specular stripe's (or clutter on the shaft), and the
      // sides' own best lines would be a pair the width bound just ruled out.
      return refuse_narrow();
    }
    // Runners-up, for a caller that can check pairs against more evidence.
    std::sort(pairs.begin(), pairs.end());
    for (size_t i = 1; i < pairs.size() && static_cast<int>(out.alternatives.size()) < o_.max_alternatives; ++i) {
      double s0, s1;
      out.alternatives.push_back({around(0, std::get<1>(pairs[i]), &s0), around(1, std::get<2>(pairs[i]), &s1)});
    }
  }
  if (o_.weak_side_ratio > 0 && o_.subpixel_refine && !grey.empty()) {
    const bool left_weak = out.left_score < o_.weak_side_ratio * out.right_score;
    const bool right_weak = out.right_score < o_.weak_side_ratio * out.left_score;
    if (left_weak || right_weak) {
      const ImageSegment& strong = left_weak ? out.right : out.left;
      ImageSegment& weak = left_weak ? out.left : out.right;
      weak = MirrorAbout(s.line_point, s.perp, strong);
      (left_weak ? out.left_score : out.right_score) = (left_weak ? out.right_score : out.left_score);
      out.mirrored_side = left_weak ? 0 : 1;
    }
  }
  // The width bound holds for whatever pair comes out, not only for the
  // pairing's candidates: the mirror rule, or the sides' own best lines when
  // a side has no candidates, can make the specular stripe's pair.
  if (min_width_px > 0 && out.left_score > 0 && out.right_score > 0 &&
      too_narrow(out.left.tip_px, out.left.base_px, out.right.tip_px, out.right.base_px))
    return refuse_narrow();
  if (out.left_score < o_.min_score || out.right_score < o_.min_score) {
    out.faint_side = true;
    out.reason = "no edge pair found (best segment scores " + std::to_string(out.left_score) + ", " +
                 std::to_string(out.right_score) + ")";
    return out;
  }
  if (o_.subpixel_refine && !grey.empty()) {
    Refine(grey, &out.left, &out.right, out.mirrored_side);
    for (auto& alt : out.alternatives) Refine(grey, &alt.first, &alt.second, -1);
  }
  out.ok = true;
  return out;
}

bool EdgeDetector::RefinedPairImplausible(const ImageSegment& searched_left, const ImageSegment& searched_right,
                                          const ImageSegment& left, const ImageSegment& right,
                                          const std::vector<cv::Point2d>& points, double min_width_px) {
  if (points.size() < 2) return false;
  cv::Point2d p0, d;
  PointsLine(points, &p0, &d);
  const cv::Point2d perp(-d.y, d.x);
  // Wider end over narrower end; +inf when the sides cross.
  auto taper = [&](const ImageSegment& l, const ImageSegment& r) {
    const auto [tip_px, base_px] = EndWidthsPx(l.tip_px, l.base_px, r.tip_px, r.base_px, p0, perp);
    const double narrow = std::min(tip_px, base_px);
    return narrow > 0 ? std::max(tip_px, base_px) / narrow : std::numeric_limits<double>::infinity();
  };
  const double after = taper(left, right);
  if (!std::isfinite(after) || after > kMaxTaperGrowth * taper(searched_left, searched_right)) return true;
  return min_width_px > 0 && NarrowerThan(left.tip_px, left.base_px, right.tip_px, right.base_px, p0, perp, min_width_px);
}

void EdgeDetector::ShiftOffShadowRamps(const cv::Mat& grey, const std::vector<cv::Point2d>& points,
                                       double min_width_px, EdgeSearchResult* result) const {
  EdgeSearchResult& out = *result;
  if (!out.ok || o_.ramp_foot_min_rise <= 0 || grey.empty() || points.size() < 2) return;
  cv::Point2d p0, d;
  PointsLine(points, &p0, &d);
  const cv::Point2d perp(-d.y, d.x);
  auto offset = [&](const cv::Point2d& q) { return (q - p0).dot(perp); };
  // The pair's midline, at its middle, off the points' line (signed px; the
  // ends' mean, so a midline that crosses the points' line still counts).
  auto centring_px = [&](const ImageSegment& l, const ImageSegment& r) {
    return 0.25 * (offset(l.tip_px) + offset(l.base_px) + offset(r.tip_px) + offset(r.base_px));
  };
  for (int side = 0; side < 2; ++side) {
    if (side == out.mirrored_side) continue;
    ImageSegment& seg = side == 0 ? out.left : out.right;
    const ImageSegment& other = side == 0 ? out.right : out.left;
    std::vector<double> feet_px;
    const int found = RampFeet(grey, seg, other, &feet_px);
    // A quarter of the side: a shadow's band often covers part of a side only.
    if (found < 6 || 4 * found < static_cast<int>(feet_px.size())) continue;
    const cv::Point2d u = (seg.base_px - seg.tip_px) * (1.0 / cv::norm(seg.base_px - seg.tip_px));
    cv::Point2d n(-u.y, u.x);
    if (n.dot(0.5 * (other.tip_px + other.base_px - seg.tip_px - seg.base_px)) < 0) n = -n;  // inward
    // Parallel, by the median foot. (A line through the feet where found
    // and through the line itself elsewhere, for a shadow along part of the
    // side, tilted too freely: replicate depth 1.74 -> 2.03 mm, orientation
    // 2.01° -> 1.81°.)
    std::vector<double> fired;
    for (double f : feet_px)
      if (!std::isnan(f)) fired.push_back(f);
    std::nth_element(fired.begin(), fired.begin() + fired.size() / 2, fired.end());
    const double foot_px = fired[fired.size() / 2];
    if (!(foot_px > 0)) continue;
    // Moving this side inward by m moves the midline by m/2 (·cos of the
    // lines' small angle): it must move toward the points' line, and by no
    // more than centres the pair — the points' line caps the ramp's foot,
    // which is only good to ±2 px.
    const double centring = centring_px(out.left, out.right);
    const double toward = -n.dot(perp) * (centring > 0 ? 1 : -1);  // > 0: the move reduces |centring|
    if (toward < 0.5) continue;
    const double move_px = std::min(foot_px, 2 * std::abs(centring) / toward);
    if (move_px < 2 * o_.ramp_foot_min_centring_px) continue;
    const ImageSegment moved{seg.tip_px + move_px * n, seg.base_px + move_px * n};
    const ImageSegment& l = side == 0 ? moved : out.left;
    const ImageSegment& r = side == 0 ? out.right : moved;
    if (min_width_px > 0 && NarrowerThan(l.tip_px, l.base_px, r.tip_px, r.base_px, p0, perp, min_width_px)) continue;
    seg = moved;
    out.ramp_shift_px[side] = move_px;
  }
}

int EdgeDetector::RampFeet(const cv::Mat& grey, const ImageSegment& seg, const ImageSegment& other,
                           std::vector<double>* feet_px) const {
  // Written by hand: no library locates a shadow's ramp across a line.
  const double len = cv::norm(seg.base_px - seg.tip_px);
  feet_px->clear();
  if (!(len > 12)) return 0;
  const cv::Point2d u = (seg.base_px - seg.tip_px) * (1.0 / len);
  cv::Point2d inward(-u.y, u.x);
  const cv::Point2d to_other = 0.5 * (other.tip_px + other.base_px) - 0.5 * (seg.tip_px + seg.base_px);
  if (to_other.dot(inward) < 0) inward = -inward;
  const double width_px = std::abs(to_other.dot(inward));
  const int depth = static_cast<int>(std::min(o_.ramp_foot_max_inward_px, 0.3 * width_px));
  if (depth < o_.ramp_foot_min_inward_px + 1) return 0;
  // Profiles every 3 px along the line, 1 px steps from the line (index 0)
  // inward to `depth`.
  const int n_across = depth + 1;
  std::vector<float> prof;
  int n_along = 0;
  for (double a = 6; a < len - 6; a += 3) {
    const cv::Point2d c = seg.tip_px + a * u;
    const cv::Point2d far = c + depth * inward;
    if (std::min(c.x, far.x) < 1 || std::min(c.y, far.y) < 1 || std::max(c.x, far.x) >= grey.cols - 2 ||
        std::max(c.y, far.y) >= grey.rows - 2)
      continue;
    for (int k = 0; k < n_across; ++k) prof.push_back(SampleGrey(grey, c + k * inward));
    ++n_along;
  }
  if (n_along < 6) return 0;
  // Each profile averaged with its 3 neighbours on either side (21 px along
  // the line): the grey levels of a dark shadow are within a few levels of
  // the noise.
  constexpr int kHalfWindow = 3;
  constexpr float kMaxJumpFraction = 0.5f;  // of the fall, in one 1-px step
  constexpr float kNoiseLevels = 3.0f;      // a rise inward by more: not a ramp
  std::vector<float> mean(n_across);
  int found = 0;
  feet_px->assign(n_along, std::nan(""));
  for (int i = 0; i < n_along; ++i) {
    const int i0 = std::max(0, i - kHalfWindow), i1 = std::min(n_along - 1, i + kHalfWindow);
    std::fill(mean.begin(), mean.end(), 0.0f);
    for (int j = i0; j <= i1; ++j)
      for (int k = 0; k < n_across; ++k) mean[k] += prof[j * n_across + k];
    for (float& m : mean) m /= static_cast<float>(i1 - i0 + 1);
    // The minimum, the deepest first (the innermost of equals).
    int v = 0;
    for (int k = 1; k < n_across; ++k)
      if (mean[k] <= mean[v]) v = k;
    if (v < o_.ramp_foot_min_inward_px) continue;
    const float fall = mean[0] - mean[v];
    if (fall < o_.ramp_foot_min_rise) continue;
    bool ramp = true;
    for (int k = 0; k < v && ramp; ++k) {
      const float step = mean[k] - mean[k + 1];  // > 0: falling inward
      ramp = step <= kMaxJumpFraction * fall && step >= -kNoiseLevels;
    }
    if (ramp) {
      (*feet_px)[i] = v - o_.ramp_foot_offset_px;
      ++found;
    }
  }
  return found;
}

void EdgeDetector::Refine(const cv::Mat& grey, ImageSegment* left_seg, ImageSegment* right_seg, int mirrored_side,
                          int only_side) const {
  const float* lut = o_.refine_gamma != 1.0 ? to_linear_.data() : nullptr;
  // For each side: along the line every 3 px, the strongest step across it
  // within the band (either polarity: next to a shadow darker than itself
  // the shaft is the brighter side), located on linear light by a parabola
  // through the derivative's peak; then a robust line through those points.
  // (Strongest rather than nearest the searched line: the search's line is
  // often a pixel or two inside, on the shading ramp of the shaft's rim;
  // on the benchmark this took the median orientation error from 2.45° to
  // 1.84°.)
  for (int side = 0; side < 2; ++side) {
    if (only_side >= 0 && side != only_side) continue;
    ImageSegment& seg = side == 0 ? *left_seg : *right_seg;
    const cv::Point2d u = (seg.base_px - seg.tip_px) * (1.0 / cv::norm(seg.base_px - seg.tip_px));
    cv::Point2d outward(-u.y, u.x);
    const ImageSegment& other = side == 0 ? *right_seg : *left_seg;
    const cv::Point2d mid_other = 0.5 * (other.tip_px + other.base_px);
    if ((0.5 * (seg.tip_px + seg.base_px) - mid_other).dot(outward) < 0) outward = -outward;
    const double len = cv::norm(seg.base_px - seg.tip_px);
    const double band = mirrored_side == side ? o_.refine_band_mirrored_px : o_.refine_band_px;
    std::vector<cv::Point2f> found;
    for (double a = 6; a < len - 6; a += 3) {
      const cv::Point2d c = seg.tip_px + a * u;
      const double offset_px = FindStep(grey, c, outward, band, static_cast<float>(o_.refine_min_relative_step), lut);
      if (!std::isnan(offset_px)) found.emplace_back(c + offset_px * outward);
    }
    if (found.size() < 6) continue;  // keep the search's line
    cv::Vec4f l;
    cv::fitLine(found, l, cv::DIST_HUBER, 0, 0.01, 0.01);
    const cv::Point2d p0(l[2], l[3]), d(l[0], l[1]);
    // Sanity: the refined line must stay close to the searched one.
    auto project = [&](const cv::Point2d& q) { return p0 + d * (q - p0).dot(d); };
    if (cv::norm(project(seg.tip_px) - seg.tip_px) > band + 1 || cv::norm(project(seg.base_px) - seg.base_px) > band + 1)
      continue;
    seg.tip_px = project(seg.tip_px);
    seg.base_px = project(seg.base_px);
  }
}

double EdgeDetector::PairWidthPx(const ImageSegment& left, const ImageSegment& right,
                                 const std::vector<cv::Point2d>& points) {
  if (points.size() < 2) return 0;
  cv::Point2d p0, d;
  PointsLine(points, &p0, &d);
  const auto [tip_px, base_px] = EndWidthsPx(left.tip_px, left.base_px, right.tip_px, right.base_px, p0, {-d.y, d.x});
  return 0.5 * (tip_px + base_px);
}

double EdgeDetector::MidlineOffsetPx(const ImageSegment& left, const ImageSegment& right,
                                     const std::vector<cv::Point2d>& points) {
  if (points.size() < 2) return 0;
  cv::Point2d p0, d;
  PointsLine(points, &p0, &d);
  const cv::Point2d perp(-d.y, d.x);
  auto offset = [&](const cv::Point2d& q) { return (q - p0).dot(perp); };
  return 0.25 * (std::abs(offset(left.tip_px) + offset(right.tip_px)) + std::abs(offset(left.base_px) + offset(right.base_px)));
}

std::vector<std::pair<ImageSegment, ImageSegment>> EdgeDetector::MirrorPairs(
    const std::vector<std::pair<ImageSegment, ImageSegment>>& pairs, const std::vector<cv::Point2d>& points,
    const cv::Mat& grey) const {
  std::vector<std::pair<ImageSegment, ImageSegment>> out;
  if (points.size() < 2) return out;
  const SearchSets s = MakeSets(points, o_);
  for (const auto& [l, r] : pairs) {
    for (int mirrored = 0; mirrored < 2; ++mirrored) {
      std::pair<ImageSegment, ImageSegment> p =
          mirrored == 0 ? std::make_pair(MirrorAbout(s.line_point, s.perp, r), r) : std::make_pair(l, MirrorAbout(s.line_point, s.perp, l));
      // Degenerate: the side lies on the points' line.
      if (cv::norm(p.first.tip_px - p.second.tip_px) < 2 || cv::norm(p.first.base_px - p.second.base_px) < 2) continue;
      if (o_.subpixel_refine && !grey.empty()) Refine(grey, &p.first, &p.second, mirrored, mirrored);
      out.push_back(p);
    }
  }
  return out;
}

}  // namespace lapose
