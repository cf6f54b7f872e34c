#include "lapose/edge_detection/edge_detection.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <tuple>

#include "lapose/contour_detection/contour_detection.h"
#include "lapose/edge_detection/edge_refiner.h"
#include "lapose/synth/test_scene.h"
#include "lapose/util/error.h"
#include "lapose/util/random.h"

namespace lapose {
namespace {

// A synthetic dark shaft on a textured background, its two edges known.
struct ShaftImage {
  cv::Mat bgr, grey, edges;
  ImageSegment left, right;  // true edges, tip end first
  std::vector<cv::Point2d> points;
};

ShaftImage MakeShaft(uint64_t seed) {
  Rng rng(seed);
  ShaftImage s;
  const cv::Size size(640, 480);
  cv::Mat bg(size, CV_8UC3);
  cv::randu(bg, cv::Scalar::all(150), cv::Scalar::all(200));
  cv::GaussianBlur(bg, s.bgr, cv::Size(0, 0), 3);
  const double ang = rng.Uniform(-M_PI, M_PI);
  const cv::Point2d tip(320 + rng.Uniform(-40, 40), 240 + rng.Uniform(-40, 40));
  const cv::Point2d u(std::cos(ang), std::sin(ang)), n(-u.y, u.x);
  const double hw_tip = rng.Uniform(14, 30), hw_base = hw_tip * rng.Uniform(1.0, 1.15), len = 400;
  // Left = viewer's left looking from tip to base = -n side with n = (-u.y, u.x)... computed from the definition below.
  const cv::Point2d a0 = tip + hw_tip * n, a1 = tip + len * u + hw_base * n;
  const cv::Point2d b0 = tip - hw_tip * n, b1 = tip + len * u - hw_base * n;
  std::vector<cv::Point> poly = {cv::Point(cvRound(a0.x * 16), cvRound(a0.y * 16)), cv::Point(cvRound(a1.x * 16), cvRound(a1.y * 16)),
                                 cv::Point(cvRound(b1.x * 16), cvRound(b1.y * 16)), cv::Point(cvRound(b0.x * 16), cvRound(b0.y * 16))};
  cv::fillConvexPoly(s.bgr, poly, cv::Scalar(25, 25, 28), cv::LINE_AA, 4);
  const cv::Point2d left_normal(u.y, -u.x);  // viewer's left of tip -> base
  const bool a_is_left = n.dot(left_normal) > 0;
  s.left = a_is_left ? ImageSegment{a0, a1} : ImageSegment{b0, b1};
  s.right = a_is_left ? ImageSegment{b0, b1} : ImageSegment{a0, a1};
  for (int k = 0; k < 5; ++k) s.points.push_back(tip + (k * 80.0) * u + cv::Point2d(rng.Normal(), rng.Normal()));
  cv::cvtColor(s.bgr, s.grey, cv::COLOR_BGR2GRAY);
  cv::Canny(s.grey, s.edges, 60, 120);
  return s;
}

double LineDistance(const cv::Point2d& q, const ImageSegment& s) {
  const cv::Point2d d = s.base_px - s.tip_px;
  return std::abs((q - s.tip_px).cross(d)) / cv::norm(d);
}

TEST(EdgeDetection, FastAndLiteralReturnTheSameLines) {
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    const ShaftImage s = MakeShaft(seed);
    EdgeSearchOptions o;
    o.subpixel_refine = false;
    o.theta_rotate_deg = 6;
    o.lambda_shift_px = 40;
    o.impl = EdgeSearchImpl::kLiteral;
    const EdgeSearchResult lit = EdgeDetector(o).Process(s.edges, s.points, s.grey);
    o.impl = EdgeSearchImpl::kFast;
    const EdgeSearchResult fast = EdgeDetector(o).Process(s.edges, s.points, s.grey);
    ASSERT_TRUE(lit.ok && fast.ok) << lit.reason << fast.reason;
    EXPECT_EQ(lit.segments_scored, fast.segments_scored);
    EXPECT_EQ(lit.left_score, fast.left_score);  // bit-identical
    EXPECT_EQ(lit.right_score, fast.right_score);
    EXPECT_EQ(lit.left.tip_px, fast.left.tip_px);
    EXPECT_EQ(lit.left.base_px, fast.left.base_px);
    EXPECT_EQ(lit.right.tip_px, fast.right.tip_px);
    EXPECT_EQ(lit.right.base_px, fast.right.base_px);
  }
}

TEST(EdgeDetection, FindsBothEdgesOfARenderedShaftAndRefinesThemBelowAPixel) {
  CameraModel cam;
  double sum_search = 0, sum_refined = 0, worst_refined = 0;
  int n = 0;
  for (const TestFrame& frame : CleanTestFrames(5, 3, &cam)) {
    const cv::Mat& bgr = frame.bgr;
    const GroundTruthRow& gt = frame.gt;
    std::vector<cv::Point2d> pts;
    for (const auto& p : gt.points) pts.emplace_back(p.u_px, p.v_px);
    ContourOptions co;
    const ContourResult contour = ContourDetector(co).Process(bgr, pts);
    cv::Mat grey;
    cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
    EdgeSearchOptions o;
    o.subpixel_refine = false;
    const EdgeSearchResult r = EdgeDetector(o).Process(contour.edges, pts, grey);
    o.subpixel_refine = true;
    const EdgeSearchResult rr = EdgeDetector(o).Process(contour.edges, pts, grey);
    ASSERT_TRUE(r.ok && rr.ok) << r.reason;
    const ImageSegment tl{{gt.edge_left.u0_px, gt.edge_left.v0_px}, {gt.edge_left.u1_px, gt.edge_left.v1_px}};
    const ImageSegment tr{{gt.edge_right.u0_px, gt.edge_right.v0_px}, {gt.edge_right.u1_px, gt.edge_right.v1_px}};
    for (const auto& [a, b, truth] : {std::tuple{r.left, rr.left, tl}, std::tuple{r.right, rr.right, tr}}) {
      // Compare at the shaft's body (a quarter and three quarters along), away from the head.
      for (double f : {0.25, 0.75}) {
        sum_search += LineDistance(a.tip_px + f * (a.base_px - a.tip_px), truth);
        const double d = LineDistance(b.tip_px + f * (b.base_px - b.tip_px), truth);
        sum_refined += d;
        worst_refined = std::max(worst_refined, d);
        ++n;
      }
    }
  }
  ASSERT_GE(n, 8);
  RecordProperty("mean_search_px", std::to_string(sum_search / n));
  RecordProperty("mean_refined_px", std::to_string(sum_refined / n));
  RecordProperty("worst_refined_px", std::to_string(worst_refined));
  EXPECT_LT(sum_search / n, 3.0);
  EXPECT_LT(sum_refined / n, 0.3);
  EXPECT_LT(worst_refined, 1.0);
  EXPECT_LT(sum_refined, sum_search);
}

// A camera blurs light, then encodes it (gamma): in the grey levels the
// blurred outline's steepest point moves toward the dark side, so a dark
// shaft looks narrower. Located on linear light (refine_gamma 2.2, the
// encoding used here), the refined lines land on the true outline.
TEST(EdgeDetection, RefinementOnLinearLightRemovesTheGammaBias) {
  double signed_lin = 0, signed_grey = 0, abs_lin = 0;
  int n = 0;
  for (uint64_t seed = 11; seed <= 14; ++seed) {
    ShaftImage s = MakeShaft(seed);
    // Redraw the shaft in linear light: background 0.45, shaft 0.02, a
    // Gaussian blur of 1.2 px, then 8-bit with gamma 1/2.2.
    // Coverage by 8×8 supersampling (pixel (x, y) covers x ± 0.5, y ± 0.5).
    constexpr int kSuper = 8;
    cv::Mat cover_hi = cv::Mat::zeros(s.grey.size() * kSuper, CV_32F);
    std::vector<cv::Point> poly;
    for (const cv::Point2d& p : {s.left.tip_px, s.left.base_px, s.right.base_px, s.right.tip_px})
      poly.emplace_back(cvRound((kSuper * (p.x + 0.5) - 0.5) * 16), cvRound((kSuper * (p.y + 0.5) - 0.5) * 16));
    cv::fillConvexPoly(cover_hi, poly, cv::Scalar(1.0), cv::LINE_8, 4);
    cv::Mat a;
    cv::resize(cover_hi, a, s.grey.size(), 0, 0, cv::INTER_AREA);
    cv::Mat light = 0.45 * (1 - a) + 0.02 * a;
    cv::GaussianBlur(light, light, cv::Size(0, 0), 1.2);
    cv::pow(light, 1 / 2.2, light);
    light.convertTo(s.grey, CV_8U, 255);
    cv::Canny(s.grey, s.edges, 60, 120);
    for (const double gamma : {2.2, 1.0}) {
      EdgeSearchOptions o;
      o.refine_gamma = gamma;
      const EdgeSearchResult r = EdgeDetector(o).Process(s.edges, s.points, s.grey);
      ASSERT_TRUE(r.ok) << r.reason;
      // Signed: + when the found line lies outside the true shaft.
      for (const auto& [found, truth, other] : {std::make_tuple(r.left, s.left, s.right), std::make_tuple(r.right, s.right, s.left)}) {
        const cv::Point2d d = truth.base_px - truth.tip_px;
        cv::Point2d out(-d.y, d.x);
        out *= 1.0 / cv::norm(out);
        if ((other.tip_px - truth.tip_px).dot(out) > 0) out = -out;
        for (const cv::Point2d& q : {found.tip_px, found.base_px, 0.5 * (found.tip_px + found.base_px)}) {
          const double e = (q - truth.tip_px).dot(out);
          if (gamma != 1.0) {
            signed_lin += e;
            abs_lin += std::abs(e);
            ++n;
          } else {
            signed_grey += e;
          }
        }
      }
    }
  }
  ASSERT_GT(n, 0);
  RecordProperty("mean_signed_linear_px", std::to_string(signed_lin / n));
  RecordProperty("mean_signed_grey_px", std::to_string(signed_grey / n));
  EXPECT_LT(std::abs(signed_lin / n), 0.08);
  EXPECT_LT(abs_lin / n, 0.2);
  // The bias the linear location removes: grey levels put the edge inside.
  EXPECT_LT(signed_grey / n, -0.2);
}

TEST(EdgeDetection, MapImplementationFindsTheLiteralLines) {
  CameraModel cam;
  double worst = 0;
  int n = 0;
  for (const TestFrame& frame : CleanTestFrames(4, 6, &cam)) {
    std::vector<cv::Point2d> pts;
    for (const auto& p : frame.gt.points) pts.emplace_back(p.u_px, p.v_px);
    const ContourResult contour = ContourDetector(ContourOptions{}).Process(frame.bgr, pts);
    EdgeSearchOptions o;
    o.subpixel_refine = false;
    o.pair_by_symmetry = false;
    o.impl = EdgeSearchImpl::kLiteral;
    const EdgeSearchResult lit = EdgeDetector(o).Process(contour.edges, pts, cv::Mat());
    o.impl = EdgeSearchImpl::kMap;
    const EdgeSearchResult map = EdgeDetector(o).Process(contour.edges, pts, cv::Mat());
    ASSERT_TRUE(lit.ok && map.ok);
    EXPECT_EQ(lit.segments_scored, map.segments_scored);
    for (const auto& [a, b] : {std::pair{lit.left, map.left}, std::pair{lit.right, map.right}}) {
      worst = std::max({worst, LineDistance(b.tip_px, a), LineDistance(b.base_px, a)});
      ++n;
    }
  }
  ASSERT_GE(n, 4);
  RecordProperty("worst_map_vs_literal_px", std::to_string(worst));
  // Near-ties between neighbouring shifts can resolve differently: one
  // λ-step (1 px) plus the interpolation's share.
  EXPECT_LT(worst, 1.5);
}

TEST(EdgeDetection, IntensityFollowsThePapersFormula) {
  cv::Mat e(20, 20, CV_8U, cv::Scalar(0));
  e.at<uint8_t>(10, 10) = 255;
  // At the edge pixel itself the own weight is zero: only neighbours count.
  EXPECT_DOUBLE_EQ(EdgeIntensity(e, {10, 10}), 0.0);
  // Half a pixel away the edge pixel dominates the weighted mean.
  const double near = EdgeIntensity(e, {10.5, 10}), far = EdgeIntensity(e, {13.5, 10});
  EXPECT_GT(near, far);
  EXPECT_GT(far, 0);
  EXPECT_EQ(EdgeIntensity(e, {2, 2}), 0.0);  // window 2-4..2+5 misses (10, 10)
}

TEST(EdgeDetection, APairNarrowerThanTheWidthFloorIsRefusedNotReturned) {
  // Only the specular stripe's two edges (20 px apart) in F'; the shaft's
  // own edges (60 px apart) have no evidence. With the width floor of the
  // points' spacing the search must say so instead of returning the stripe.
  cv::Mat edges(400, 800, CV_8U, cv::Scalar(0));
  cv::line(edges, {0, 190}, {799, 190}, cv::Scalar(255));
  cv::line(edges, {0, 210}, {799, 210}, cv::Scalar(255));
  const std::vector<cv::Point2d> pts = {{200, 200}, {300, 200}, {400, 200}, {500, 200}, {600, 200}};
  EdgeSearchOptions o;
  o.subpixel_refine = false;
  const EdgeDetector detector(o);
  const EdgeSearchResult free = detector.Process(edges, pts, cv::Mat());
  ASSERT_TRUE(free.ok);
  EXPECT_NEAR(LineDistance({400, 190}, free.left) + LineDistance({400, 210}, free.right), 0, 1.5);
  const EdgeSearchResult floored = detector.Process(edges, pts, cv::Mat(), 45.0);
  EXPECT_FALSE(floored.ok);
  EXPECT_TRUE(floored.no_wide_pair);
  EXPECT_NE(floored.reason.find("45 px wide"), std::string::npos) << floored.reason;
}

TEST(EdgeDetection, TheWidthFloorIsHeldAtThePairsMiddle) {
  // A shaft tilted away from the scope: 54 px wide at its tip end, 66 px at
  // its base end (60 in the middle), and fainter clutter 90 px apart
  // outside it. A floor of 57 px (a learned mask that came out wide) must
  // let the true pair through, which it is at its middle; held at the
  // narrower end (53 px), it refused the shaft.
  cv::Mat edges(400, 800, CV_8U, cv::Scalar(0));
  cv::line(edges, {200, 173}, {600, 167}, cv::Scalar(255));
  cv::line(edges, {200, 227}, {600, 233}, cv::Scalar(255));
  for (int x = 150; x < 650; x += 10) {
    cv::line(edges, {x, 155}, {x + 3, 155}, cv::Scalar(255));
    cv::line(edges, {x, 245}, {x + 3, 245}, cv::Scalar(255));
  }
  const std::vector<cv::Point2d> pts = {{200, 200}, {300, 200}, {400, 200}, {500, 200}, {600, 200}};
  EdgeSearchOptions o;
  o.subpixel_refine = false;
  const EdgeSearchResult r = EdgeDetector(o).Process(edges, pts, cv::Mat(), 57.0);
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_NEAR(LineDistance({200, 173}, r.left) + LineDistance({600, 167}, r.left), 0, 2.0);
  EXPECT_NEAR(LineDistance({200, 227}, r.right) + LineDistance({600, 233}, r.right), 0, 2.0);
  // A floor above its middle width (64 px) refuses it: the 90-px clutter
  // pair is what clears that floor.
  const EdgeSearchResult high = EdgeDetector(o).Process(edges, pts, cv::Mat(), 64.0);
  ASSERT_TRUE(high.ok) << high.reason;
  EXPECT_LT(LineDistance({400, 155}, high.left) + LineDistance({400, 245}, high.right), 2.0);
}

TEST(EdgeDetection, TheWidthFloorHoldsAfterTheMirrorRule) {
  // One strong edge 10 px from the points' line (a specular stripe's) and a
  // faint, broken one 35 px away on the other side (the shaft's, in
  // shadow). The pair clears the 40-px floor; the faint side then counts as
  // weak and the mirror rule replaces it by the strong side's mirror image,
  // 20 px apart: that pair must be refused too, not returned.
  cv::Mat edges(400, 800, CV_8U, cv::Scalar(0));
  cv::line(edges, {0, 190}, {799, 190}, cv::Scalar(255));
  for (int x = 0; x < 800; x += 40) cv::line(edges, {x, 235}, {x + 7, 235}, cv::Scalar(255));
  const cv::Mat grey(400, 800, CV_8U, cv::Scalar(128));
  const std::vector<cv::Point2d> pts = {{200, 200}, {300, 200}, {400, 200}, {500, 200}, {600, 200}};
  EdgeSearchOptions o;
  const EdgeDetector detector(o);
  const EdgeSearchResult unfloored = detector.Process(edges, pts, grey);
  ASSERT_TRUE(unfloored.ok) << unfloored.reason;
  ASSERT_GE(unfloored.mirrored_side, 0);  // the rule did fire
  const EdgeSearchResult floored = detector.Process(edges, pts, grey, 40.0);
  EXPECT_FALSE(floored.ok);
  EXPECT_TRUE(floored.no_wide_pair);
  o.weak_side_ratio = 0;  // without the rule the 45-px pair stands
  const EdgeSearchResult unmirrored = EdgeDetector(o).Process(edges, pts, grey, 40.0);
  ASSERT_TRUE(unmirrored.ok) << unmirrored.reason;
  EXPECT_NEAR(LineDistance({400, 190}, unmirrored.left) + LineDistance({400, 235}, unmirrored.right), 0, 1.5);
}

// A dark shaft whose left side lies next to its own soft shadow, a ramp
// 12 px wide up to the lit background; its right side is a sharp step. The
// shaft is Lambertian under the scope's light (brightness ∝ the cosine of
// the surface's angle: darkest at its rims), as the generator renders it.
struct ShadowedShaft {
  cv::Mat grey;
  ImageSegment left, right;
  std::vector<cv::Point2d> points;
};

ShadowedShaft MakeShadowedShaft(uint64_t seed) {
  Rng rng(seed);
  ShadowedShaft s;
  const cv::Size size(480, 480);
  const double ang = 80.0 * M_PI / 180;  // tip at the bottom, shaft toward the top right
  const cv::Point2d u(std::cos(ang), -std::sin(ang)), tip(230, 440);
  const cv::Point2d left_normal(u.y, -u.x);  // viewer's left of tip -> base
  const double half_width_px = 30, length_px = 400;
  cv::Mat f(size, CV_32F);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      const double across = (cv::Point2d(x, y) - tip).dot(left_normal);  // + toward the left side
      const double inside = std::abs(across) / half_width_px;
      double v;
      if (inside <= 1)
        v = 12 + 55 * std::sqrt(1 - inside * inside);
      else if (across < 0)
        v = 150;  // right: sharp
      else
        v = std::min(150.0, 35 + (across - half_width_px) * (150.0 - 35) / 12);
      f.at<float>(y, x) = static_cast<float>(v + 2.0 * rng.Normal());
    }
  cv::GaussianBlur(f, f, cv::Size(0, 0), 1.2);  // the scope's blur
  f.convertTo(s.grey, CV_8U);
  s.left = {tip + half_width_px * left_normal, tip + length_px * u + half_width_px * left_normal};
  s.right = {tip - half_width_px * left_normal, tip + length_px * u - half_width_px * left_normal};
  for (int k = 0; k < 5; ++k) s.points.push_back(tip + (k * 80.0) * u);
  return s;
}

TEST(EdgeDetection, ASideOnItsShadowsRampMovesToTheShaft) {
  const ShadowedShaft s = MakeShadowedShaft(5);
  const cv::Point2d left_normal = (s.left.tip_px - s.right.tip_px) * (1.0 / 60);
  EdgeSearchResult found;
  found.ok = true;
  // The refinement's steepest step in linear light: high on the ramp.
  found.left = {s.left.tip_px + 13.0 * left_normal, s.left.base_px + 13.0 * left_normal};
  found.right = s.right;
  const EdgeDetector detector{EdgeSearchOptions{}};
  detector.ShiftOffShadowRamps(s.grey, s.points, 0.0, &found);
  EXPECT_GT(found.ramp_shift_px[0], 8.0);
  EXPECT_EQ(found.ramp_shift_px[1], 0.0);
  // The foot is ramp_foot_offset_px from the darkest column, whole pixels:
  // good to about 2 px (here 13 px off before).
  EXPECT_LT(LineDistance(found.left.tip_px, s.left), 2.5);
  EXPECT_LT(LineDistance(found.left.base_px, s.left), 2.5);
  EXPECT_EQ(found.right.tip_px, s.right.tip_px);

  // The true pair stays: the sharp side has no ramp, the shadowed side's
  // minimum is the line itself.
  EdgeSearchResult truth;
  truth.ok = true;
  truth.left = s.left;
  truth.right = s.right;
  detector.ShiftOffShadowRamps(s.grey, s.points, 0.0, &truth);
  EXPECT_EQ(truth.ramp_shift_px[0], 0.0);
  EXPECT_EQ(truth.ramp_shift_px[1], 0.0);

  // Points that say the wide pair is centred: nothing moves (the points'
  // line judges, the ramp alone does not).
  std::vector<cv::Point2d> centred = s.points;
  for (auto& p : centred) p += 6.5 * left_normal;
  EdgeSearchResult judged = found;
  judged.left = {s.left.tip_px + 13.0 * left_normal, s.left.base_px + 13.0 * left_normal};
  judged.ramp_shift_px[0] = 0;
  detector.ShiftOffShadowRamps(s.grey, centred, 0.0, &judged);
  EXPECT_EQ(judged.ramp_shift_px[0], 0.0);

  // Off: nothing moves.
  EdgeSearchOptions off;
  off.ramp_foot_min_rise = 0;
  EdgeSearchResult unmoved = judged;
  EdgeDetector(off).ShiftOffShadowRamps(s.grey, s.points, 0.0, &unmoved);
  EXPECT_EQ(unmoved.ramp_shift_px[0], 0.0);
  EXPECT_EQ(unmoved.left.tip_px, judged.left.tip_px);
}

TEST(EdgeDetection, NoEdgesOrNoPointsMeansNoLines) {
  cv::Mat blank(200, 200, CV_8U, cv::Scalar(0));
  EdgeSearchOptions o;
  const EdgeSearchResult r = EdgeDetector(o).Process(blank, {{50, 50}, {150, 150}}, cv::Mat());
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.reason.find("no edge pair"), std::string::npos);
  EXPECT_FALSE(EdgeDetector(o).Process(blank, {{50, 50}}, cv::Mat()).ok);
  o.theta_rotate_step_deg = 0;
  EXPECT_THROW(o.Check(), InputError);
}

TEST(EdgeDetection, ARefinedPairThatTurnsASideIsImplausible) {
  // The searched pair: 54 px wide at the tip end, 66 px at the base end
  // (taper 1.22, a shaft tilted away from the scope).
  const std::vector<cv::Point2d> pts = {{200, 200}, {300, 200}, {400, 200}, {500, 200}, {600, 200}};
  const ImageSegment left{{200, 173}, {600, 167}}, right{{200, 227}, {600, 233}};
  // A refinement that moves both sides by a pixel or two keeps its taper:
  // plausible, with or without a floor below its width.
  const ImageSegment left_moved{{200, 174.5}, {600, 168}}, right_moved{{200, 226}, {600, 231.5}};
  EXPECT_FALSE(EdgeDetector::RefinedPairImplausible(left, right, left_moved, right_moved, pts, 0.0));
  EXPECT_FALSE(EdgeDetector::RefinedPairImplausible(left, right, left_moved, right_moved, pts, 50.0));
  // ... but not below a floor over its middle width (57 px here).
  EXPECT_TRUE(EdgeDetector::RefinedPairImplausible(left, right, left_moved, right_moved, pts, 60.0));
  // One side turned by 22 px at its tip end: 32 / 66 px, taper 2.06 = 1.69x
  // the searched pair's (seed 9031 frame 131 in kind).
  const ImageSegment left_turned{{200, 195}, {600, 167}};
  EXPECT_TRUE(EdgeDetector::RefinedPairImplausible(left, right, left_turned, right, pts, 0.0));
  // Turned by 14 px: 40 / 66 px, taper 1.65 = 1.35x, still within a
  // shaft's (a real close-up's refined pairs reach that).
  EXPECT_FALSE(EdgeDetector::RefinedPairImplausible(left, right, {{200, 187}, {600, 167}}, right, pts, 0.0));
  // Sides that cross are never a shaft's.
  EXPECT_TRUE(EdgeDetector::RefinedPairImplausible(left, right, {{200, 240}, {600, 167}}, right, pts, 0.0));
}

// The edge refiner's strips stay within max_span_widths pair widths of the
// tip (far up the shaft the refined pair comes out too narrow; see
// EdgeRefinerOptions), spread evenly from behind the head; 0 reaches the
// side's far end as before.
TEST(EdgeRefinerStrips, StayWithinTheSpanFromTheTip) {
  EdgeRefinerOptions o;  // from 0.6 to 8 pair widths
  o.strips_per_side = 8;
  const std::vector<double> s = StripStationsPx(1000, 50, o);
  ASSERT_EQ(s.size(), 8u);
  EXPECT_NEAR(s.front(), 30 + 0.5 / 8 * 370, 1e-9);
  EXPECT_NEAR(s.back(), 30 + 7.5 / 8 * 370, 1e-9);
  EXPECT_LE(s.back(), 8 * 50.0);
  for (size_t i = 1; i < s.size(); ++i) EXPECT_NEAR(s[i] - s[i - 1], 370 / 8.0, 1e-9);
  // A side shorter than the span: the strips spread over the whole of it.
  EXPECT_NEAR(StripStationsPx(300, 50, o).back(), 30 + 7.5 / 8 * 270, 1e-9);
  o.max_span_widths = 0;
  EXPECT_NEAR(StripStationsPx(1000, 50, o).back(), 30 + 7.5 / 8 * 970, 1e-9);
  EXPECT_TRUE(StripStationsPx(0, 50, o).empty());
  o.max_span_widths = 1.2;  // inside the head margin + 1
  EXPECT_THROW(o.Check(), InputError);
}

// Frames upscaled 2.5x or more to the working width (512 px wide and
// under) get the small-frame model (EdgeRefinerOptions::small_frame_model);
// native frames and those upscaled less (960 and 640 wide) keep `model`; "none" on either side turns the choice off.
TEST(EdgeRefinerOptions, TheSmallFrameModelIsForFramesUpscaledEnough) {
  EdgeRefinerOptions o;
  const std::string shipped_small = o.SmallFrameModelPath();
  EXPECT_NE(shipped_small.find("lapose-edge-refiner-small.onnx"), std::string::npos) << shipped_small;
  EXPECT_EQ(o.ForUpscale(1.0).model, "model");
  EXPECT_EQ(o.ForUpscale(1280.0 / 960).model, "model");  // 960x540
  EXPECT_FALSE(o.UsesSmallFrameModel(1280.0 / 960));
  EXPECT_EQ(o.ForUpscale(2.0).model, "model");  // 640 wide
  EXPECT_EQ(o.ForUpscale(2.5).model, shipped_small);  // 512 wide
  EXPECT_EQ(o.ForUpscale(1280.0 / 384).model, shipped_small);  // 384x288
  EXPECT_TRUE(o.UsesSmallFrameModel(1280.0 / 480));
  // Everything but the model carries over.
  o.strips_per_side = 9;
  EXPECT_EQ(o.ForUpscale(3.0).strips_per_side, 9);
  o.small_frame_model = "other.onnx";
  EXPECT_EQ(o.ForUpscale(3.0).model, "other.onnx");
  o.small_frame_min_upscale = 1.5;
  EXPECT_EQ(o.ForUpscale(1.4).model, "model");
  EXPECT_EQ(o.ForUpscale(2.0).model, "other.onnx");
  o.small_frame_model = "none";
  EXPECT_EQ(o.ForUpscale(4.0).model, "model");
  EXPECT_EQ(o.SmallFrameModelPath(), "none");
  o.small_frame_model = "model";
  o.model = "none";  // the refiner off is off on every frame
  EXPECT_EQ(o.ForUpscale(4.0).model, "none");
  EXPECT_NO_THROW(o.Check());
  o.small_frame_min_upscale = 0.9;
  EXPECT_THROW(o.Check(), InputError);
  o.small_frame_min_upscale = 2.5;
  o.small_frame_model = "";
  EXPECT_THROW(o.Check(), InputError);
}

// A paired model's opposite strip sits at the foot of the station on the
// other side, perpendicular to that side, and only where the foot falls on
// the side itself: beyond its tip or base end there is no side to see.
TEST(EdgeRefinerStrips, TheOppositeStripSitsAtTheFootOnTheOtherSide) {
  const ImageSegment other{{0, 0}, {300, 400}};  // 500 px long, direction (0.6, 0.8)
  const cv::Point2d t(0.6, 0.8), n(-0.8, 0.6);
  cv::Point2d foot;
  // 200 px along the other side and 40 px across it.
  ASSERT_TRUE(OppositeStripCentre(other, 200.0 * t + 40.0 * n, &foot));
  EXPECT_NEAR(foot.x, 120.0, 1e-9);
  EXPECT_NEAR(foot.y, 160.0, 1e-9);
  // Just inside its ends there is still a side; past them, none.
  EXPECT_TRUE(OppositeStripCentre(other, 1.0 * t - 30.0 * n, &foot));
  EXPECT_TRUE(OppositeStripCentre(other, 499.0 * t + 30.0 * n, &foot));
  EXPECT_FALSE(OppositeStripCentre(other, -5.0 * t + 30.0 * n, &foot));
  EXPECT_FALSE(OppositeStripCentre(other, 505.0 * t + 30.0 * n, &foot));
  EXPECT_FALSE(OppositeStripCentre(ImageSegment{{10, 10}, {10, 10}}, cv::Point2d(20, 20), &foot));
}

}  // namespace
}  // namespace lapose
