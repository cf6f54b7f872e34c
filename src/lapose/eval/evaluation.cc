#include "lapose/eval/evaluation.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numeric>
#include <optional>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "lapose/camera/working_resolution.h"
#include "lapose/eval/plots.h"
#include "lapose/util/error.h"
#include "lapose/util/progress.h"
#include "lapose/util/random.h"

namespace lapose {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;
double Ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }

Json Stats(std::vector<double> v) {
  if (v.empty()) return {{"mean", nullptr}, {"std", nullptr}, {"p95", nullptr}, {"median", nullptr}};
  const double mean = std::accumulate(v.begin(), v.end(), 0.0) / v.size();
  double var = 0;
  for (double x : v) var += (x - mean) * (x - mean);
  std::sort(v.begin(), v.end());
  auto q = [&](double p) { return v[std::min(v.size() - 1, static_cast<size_t>(std::floor(p * (v.size() - 1) + 0.5)))]; };
  return {{"mean", mean}, {"std", std::sqrt(var / v.size())}, {"p95", q(0.95)}, {"median", q(0.5)}};
}

// Angle (deg) between `found` and the line `truth`.
double EdgeAngleErrorDeg(const ImageSegment& found, const EdgeLine2d& truth) {
  const cv::Point2d d = found.base_px - found.tip_px, t(truth.u1_px - truth.u0_px, truth.v1_px - truth.v0_px);
  const double c = std::abs(d.dot(t)) / (cv::norm(d) * cv::norm(t) + 1e-12);
  return std::acos(std::min(1.0, c)) * 180 / M_PI;
}

// The diagnostic picture of one frame (EvalOptions::debug_error_mm), cropped
// to the shaft's surroundings: contour edges in blue, true edge lines in
// green, estimated ones in red, the junction in magenta, points in yellow.
cv::Mat DebugPicture(const cv::Mat& bgr, const GroundTruthRow& gt, const std::vector<cv::Point2d>& pts,
                     const GeometryWork& w) {
  cv::Mat img = bgr.clone();
  const cv::Mat& edges = w.contour.edges;
  if (!edges.empty() && edges.size() == img.size()) img.setTo(cv::Scalar(255, 80, 0), edges);
  auto line = [&](cv::Point2d a, cv::Point2d b, cv::Scalar c) { cv::line(img, a, b, c, 1, cv::LINE_AA); };
  if (gt.edges_valid)
    for (const auto* e : {&gt.edge_left, &gt.edge_right}) line({e->u0_px, e->v0_px}, {e->u1_px, e->v1_px}, {0, 220, 0});
  const GeometryResult& r = w.result;
  for (const auto& alt : r.edges.alternatives)
    for (const auto* e : {&alt.first, &alt.second}) line(e->tip_px, e->base_px, {0, 140, 255});
  if (r.edges.ok)
    for (const auto* e : {&r.edges.left, &r.edges.right}) line(e->tip_px, e->base_px, {0, 0, 255});
  if (r.tip.ok) cv::circle(img, r.tip.junction_px, 5, {255, 0, 255}, 1, cv::LINE_AA);
  for (const auto& p : pts) cv::circle(img, p, 4, {0, 255, 255}, 1, cv::LINE_AA);
  cv::Rect box;
  for (const auto& p : pts) box |= cv::Rect(cvRound(p.x) - 150, cvRound(p.y) - 150, 300, 300);
  box &= cv::Rect(0, 0, img.cols, img.rows);
  cv::Mat out = box.area() > 0 ? img(box).clone() : img;
  char text[200];
  std::snprintf(text, sizeof(text), "frame %d cam %d %s", gt.frame, gt.camera, r.ok ? "pose" : r.reason.c_str());
  cv::putText(out, text, {5, 18}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {255, 255, 255}, 1, cv::LINE_AA);
  return out;
}

// Signed distance of p from the line a-b, + on the side away from `other`.
double OutsideDistance(const cv::Point2d& p, const cv::Point2d& a, const cv::Point2d& b, const cv::Point2d& other) {
  const double len = cv::norm(b - a);
  if (len <= 0) return 0;
  cv::Point2d n(-(b - a).y / len, (b - a).x / len);
  if ((other - a).dot(n) > 0) n = -n;
  return (p - a).dot(n);
}
}  // namespace

double SignedEdgeError(const ImageSegment& found, const EdgeLine2d& truth, const EdgeLine2d& other) {
  const cv::Point2d a(truth.u0_px, truth.v0_px), b(truth.u1_px, truth.v1_px);
  const cv::Point2d other_mid(0.5 * (other.u0_px + other.u1_px), 0.5 * (other.v0_px + other.v1_px));
  return 0.5 * (OutsideDistance(found.tip_px, a, b, other_mid) + OutsideDistance(found.base_px, a, b, other_mid));
}

std::pair<double, double> PairWidthErrorAtEnds(const CameraModel& camera, const ImageSegment& left,
                                               const ImageSegment& right, const EdgeLine2d& truth_left,
                                               const EdgeLine2d& truth_right) {
  const std::vector<cv::Point2d> u = camera.UndistortPixels(
      {{truth_left.u0_px, truth_left.v0_px}, {truth_left.u1_px, truth_left.v1_px}, {truth_right.u0_px, truth_right.v0_px},
       {truth_right.u1_px, truth_right.v1_px}, left.tip_px, left.base_px, right.tip_px, right.base_px});
  const cv::Point2d lmid = 0.5 * (u[0] + u[1]), rmid = 0.5 * (u[2] + u[3]);
  const double tip = OutsideDistance(u[4], u[0], u[1], rmid) + OutsideDistance(u[6], u[2], u[3], lmid);
  const double base = OutsideDistance(u[5], u[0], u[1], rmid) + OutsideDistance(u[7], u[2], u[3], lmid);
  return {tip, base};
}

void GeometryPipelineOptions::Check() const {
  if (!(fuse_points_sigma_px >= 0 && fuse_edges_sigma_px >= 0 && fuse_junction_sigma_px >= 0))
    throw InputError("fuse_points_sigma_px, fuse_edges_sigma_px and fuse_junction_sigma_px must be >= 0 (px; 0: no fusion)");
  if (!(mirror_retry_residual_px >= 0)) throw InputError("mirror_retry_residual_px must be >= 0 (px; 0: off)");
  if (!(second_chance_asymmetry_px >= 0))
    throw InputError("second_chance_asymmetry_px must be >= 0 (px; 0: only when no edge pair is found)");
  if (!(mirror_asymmetry_px >= 0 && mirror_prior_margin_deg >= 0))
    throw InputError("mirror_asymmetry_px and mirror_prior_margin_deg must be >= 0 (px, deg; 0 px: off)");
  if (!(mask_width_floor >= 0 && mask_width_floor < 1))
    throw InputError("mask_width_floor must be in [0, 1) (a fraction of the learned mask's width)");
  if (!(incision_pair_recheck_cost >= 0) || !(incision_pair_cost_ratio > 0 && incision_pair_cost_ratio <= 1))
    throw InputError("incision_pair_recheck_cost must be >= 0 (0: off) and incision_pair_cost_ratio in (0, 1]");
  if (!(max_pose_incision_cost >= 0)) throw InputError("max_pose_incision_cost must be >= 0 (0: off)");
  if (!(faint_edges_min_score >= 0 && faint_edges_min_score < 1))
    throw InputError("faint_edges_min_score must be in [0, 1) (a fraction of full edge intensity; 0: off)");
  if (faint_edges_min_score > 0 && !(faint_edges_min_score < edges.min_score))
    throw InputError("faint_edges_min_score (" + std::to_string(faint_edges_min_score) +
                     ") must be below edges.min_score (" + std::to_string(edges.min_score) +
                     "): its search accepts sides the first searches refused; 0 turns it off");
  if (!(width_floor_mask_fallback >= 0 && width_floor_mask_fallback < 1))
    throw InputError("width_floor_mask_fallback must be in [0, 1) (a fraction of the learned mask's width; 0: off)");
  incision.Check();
  contour.Check();
  edges.Check();
  edge_refiner.Check();
  tip.Check();
  pose.Check();
  if (contour.variant == ContourVariant::kCannyFast && contour.roi_margin_px < edges.lambda_shift_px + 6)
    throw InputError("contour.roi_margin_px (" + std::to_string(contour.roi_margin_px) +
                     ") must cover the edge search: at least edges.lambda_shift_px + 6");
}

void GeometryPipelineOptions::ApplyContourDefaults() {
  if (contour.variant != ContourVariant::kMask) return;
  edges.pair_by_symmetry = false;
  edges.weak_side_ratio = 0;
  edges.subpixel_refine = false;
  edges.ramp_foot_min_rise = 0;  // a mask outline has no shadow
  mirror_retry_residual_px = 0;  // a mask outline has both sides
  edge_refiner.model = "none";   // and lies on the silhouette already
  // ... and its lines are precise: fused with the points as 1 px lines, the
  // benchmark's orientation error rose from 0.58° to 1.0°; as 0.2 px lines it
  // is 0.54° and the depth error 0.15 mm instead of 0.42 (90 frames).
  fuse_edges_sigma_px = 0.2;
}

void EvalOptions::Check() const {
  if (detector.empty()) throw InputError("--detector: give oracle, model or PATH.onnx");
  if (detector != "oracle") detector_options.Check();
  if (!(oracle_noise_px >= 0)) throw InputError("--oracle-noise-px must be >= 0");
  if (!(oracle_dropout >= 0 && oracle_dropout <= 1)) throw InputError("--oracle-dropout must be in [0, 1]");
  if (max_frames < 0) throw InputError("--max-frames must be >= 0");
  if (!(debug_error_mm >= 0)) throw InputError("--debug-error-mm must be >= 0");
  if (!(min_working_width_px >= 0)) throw InputError("--min-working-width must be >= 0 (px; 0: never upscale)");
  if (debug_max_frames < 0) throw InputError("--debug-max-frames must be >= 0");
  depth_smoothing.Check();
}

namespace {
// Median run of mask pixels across the line through the first and last point,
// sampled every 4 px between them (px; 0 when the mask is empty there).
double MaskWidthAcross(const ShaftMaskView& mask, const std::vector<cv::Point2d>& pts) {
  const cv::Point2d a = pts.front(), b = pts.back();
  const double len = cv::norm(b - a);
  if (mask.empty() || len < 8) return 0;
  const cv::Point2d u = (b - a) * (1.0 / len), n(-u.y, u.x);
  auto on = [&](const cv::Point2d& q) { return mask.On(cvRound(q.x), cvRound(q.y)); };
  std::vector<double> widths;
  for (double t = 0; t <= len; t += 4) {
    const cv::Point2d c = a + t * u;
    if (!on(c)) continue;
    double lo = 0, hi = 0;
    while (lo < 400 && on(c - (lo + 1) * n)) ++lo;
    while (hi < 400 && on(c + (hi + 1) * n)) ++hi;
    widths.push_back(lo + hi + 1);
  }
  if (widths.empty()) return 0;
  std::nth_element(widths.begin(), widths.begin() + widths.size() / 2, widths.end());
  return widths[widths.size() / 2];
}
}  // namespace

void CheckDetectorForContour(const ContourOptions& contour, const PixelDetector& detector) {
  if (contour.variant == ContourVariant::kSegmentation && !detector.has_shaft_mask())
    throw InputError("--contour segmentation needs a detector with a shaft mask (a lapose heatmap model); " +
                     detector.Describe() + " has none: use --contour canny_chroma");
}

bool GeometryContourStage(const cv::Mat& bgr, const ShaftMaskView& shaft_mask, const GeometryPipelineOptions& o,
                          GeometryWork* w) {
  GeometryResult& r = w->result;
  auto t0 = Clock::now();
  if (w->points.size() < 2 || bgr.empty()) {
    r.failed_stage = "detect";
    r.reason = bgr.empty() ? "empty frame" : "fewer than two shaft points detected";
    return false;
  }
  const bool no_mask = o.contour.variant == ContourVariant::kMask ? shaft_mask.frame.empty() : shaft_mask.empty();
  if (UsesMask(o.contour.variant) && no_mask) {
    r.failed_stage = "contour";
    r.reason = std::string("the ") + ContourVariantName(o.contour.variant) + " contour variant needs a shaft mask";
    return false;
  }
  // One grey conversion serves the contour, the edge refinement and the tip search.
  cv::cvtColor(bgr, w->grey, cv::COLOR_BGR2GRAY);
  w->bgr = bgr;
  const ContourDetector contour_detector(o.contour);
  if (o.contour.variant == ContourVariant::kSegmentation) {
    // The detector's logits rasterized around the points only (a frame-size
    // mask from the detector costs up to 10 ms where the network sees faint
    // shaft far from the tool; lapose bench).
    const cv::Mat mask = !shaft_mask.frame.empty()
                             ? shaft_mask.frame
                             : shaft_mask.logits.FrameMask(bgr.size(), contour_detector.PointsBox(w->points, bgr.size()));
    w->contour = contour_detector.ProcessSegmentation(bgr, mask, w->points, w->grey);
  } else if (o.contour.variant == ContourVariant::kMask)
    w->contour = contour_detector.ProcessMask(shaft_mask.frame);
  else
    w->contour = contour_detector.Process(bgr, w->points, w->grey);
  if (o.contour.variant != ContourVariant::kMask && (o.mask_width_floor > 0 || o.width_floor_mask_fallback > 0) &&
      !shaft_mask.empty())
    w->mask_width_px = MaskWidthAcross(shaft_mask, w->points);
  r.contour_ms = Ms(t0, Clock::now());
  return true;
}

bool GeometryEdgeStage(const GeometryPipelineOptions& o, GeometryWork* w) {
  GeometryResult& r = w->result;
  const auto& points = w->points;
  const auto& point_index = w->point_index;
  auto t1 = Clock::now();
  double min_width_px = 0;
  if (w->spacing_mm > 0) {
    const int last = point_index.empty() ? static_cast<int>(points.size()) - 1 : point_index.back();
    const int first = point_index.empty() ? 0 : point_index.front();
    if (last > first) {
      const double px_per_step = cv::norm(points.back() - points.front()) / (last - first);
      // 0.8: perspective makes the spacing vary along the shaft.
      min_width_px = 0.8 * 2 * o.pose.shaft_radius_mm * px_per_step / w->spacing_mm;
    }
  }
  double spacing_floor_px = min_width_px;  // 0 without the points' spacing
  if (min_width_px <= 0 && w->mask_width_px > 0) min_width_px = o.mask_width_floor * w->mask_width_px;
  // Runner-up pairs are only worth refining when the last stage can judge
  // them: by the points' reprojection (needs the spacing). (Judging them by
  // their agreement with the learned mask, tried for the segmentation
  // contour, made it six times worse: the mask is up to 1.3x the shaft's
  // width on dark floors, so it picked a tissue edge ~10 px outside;
  // models/README.md, "Segmentation contour".)
  EdgeSearchOptions edge_options = o.edges;
  const bool pairs_judged = o.choose_pair_by_points && w->spacing_mm > 0;
  if (!pairs_judged) edge_options.max_alternatives = 0;
  const EdgeDetector edge_detector(edge_options);
  r.edges = edge_detector.Process(w->contour.edges, points, w->grey, min_width_px);
  auto midline_offset = [&](const EdgeSearchResult& e) {
    return e.ok ? EdgeDetector::MidlineOffsetPx(e.left, e.right, points) : 1e18;
  };
  const bool astray = o.second_chance_asymmetry_px > 0 && midline_offset(r.edges) > o.second_chance_asymmetry_px;
  const bool colour_edges =
      o.contour.variant == ContourVariant::kCannyChroma || o.contour.variant == ContourVariant::kSegmentation;
  if ((!r.edges.ok || astray) && colour_edges && !w->contour.brightness_added) {
    // No shaft-wide pair in the chroma edges, or one off the points' line:
    // try again with brightness edges added (the contour module's second
    // chance, see AddBrightnessEdges), and keep the better-centred pair.
    ContourDetector(o.contour).AddBrightnessEdges(w->grey, &w->contour);
    EdgeSearchResult retry = edge_detector.Process(w->contour.edges, points, w->grey, min_width_px);
    if (retry.ok && midline_offset(retry) < midline_offset(r.edges)) r.edges = std::move(retry);
    else if (!r.edges.ok) r.edges = std::move(retry);  // keeps the retry's reason
  }
  const double fallback_floor_px = o.width_floor_mask_fallback * w->mask_width_px;
  if (!r.edges.ok && r.edges.no_wide_pair && fallback_floor_px > 0 && fallback_floor_px < min_width_px) {
    // Still no pair as wide as the floor, after the second chance too: the
    // floor may overstate the width (see the option). The rest of the stage
    // then works with the lower floor.
    EdgeSearchResult retry = edge_detector.Process(w->contour.edges, points, w->grey, fallback_floor_px);
    if (retry.ok) {
      r.edges = std::move(retry);
      min_width_px = fallback_floor_px;
      if (spacing_floor_px > 0) spacing_floor_px = fallback_floor_px;
      r.width_floor_lowered = true;
    }
  }
  if (!r.edges.ok && r.edges.faint_side && o.faint_edges_min_score > 0) {
    // Last: a side with edges too faint for the search's score, after every
    // search above (so a frame that one of them gives a pair keeps it).
    EdgeSearchOptions faint_options = edge_options;
    faint_options.min_score = o.faint_edges_min_score;
    EdgeSearchResult retry = EdgeDetector(faint_options).Process(w->contour.edges, points, w->grey, min_width_px);
    if (retry.ok) {
      r.edges = std::move(retry);
      r.faint_edges = true;
    }
  }
  // A side left on its shadow's ramp: after the choice above, which compares
  // the searches' own pairs.
  edge_detector.ShiftOffShadowRamps(w->grey, points, min_width_px, &r.edges);
  // Last, the learned refiner places the chosen pair's sides on the
  // silhouette (after every rule above, which choose the pair; it only
  // moves sides, and refuses moves larger than it was trained for).
  if (w->edge_refiner && r.edges.ok && !w->bgr.empty()) {
    const ImageSegment searched_left = r.edges.left, searched_right = r.edges.right;
    r.edge_refinement = w->edge_refiner->Refine(w->bgr, &r.edges.left, &r.edges.right, w->camera);
    // The refiner may move each side by up to 24 px at either end; where it
    // turns a side onto something else the pair comes out tapered as no
    // shaft is, and the search's pair it started from is then seldom the
    // shaft's either (seed 9031 frame 131: the search's left side 12.5 px
    // outside, 26 mm off in depth; the refiners turned that side, the ends'
    // width ratio 1.06 -> 2.3 (the model before) and -> 1.8 (blur-trained),
    // 144 mm off): no pair for this frame.
    if ((r.edge_refinement.moved[0] || r.edge_refinement.moved[1]) &&
        EdgeDetector::RefinedPairImplausible(searched_left, searched_right, r.edges.left, r.edges.right, points,
                                             spacing_floor_px)) {
      r.edge_refinement.implausible = true;
      r.edges.ok = false;
      r.edges.reason = "the edge refiner turned a side: the pair tapers as no shaft does";
    }
  }
  w->edge_min_width_px = min_width_px;
  w->edge_spacing_floor_px = spacing_floor_px;
  r.edges_ms = Ms(t1, Clock::now());
  if (!r.edges.ok) {
    r.failed_stage = "edges";
    r.reason = r.edges.reason;
    return false;
  }
  return true;
}


namespace {
// Pixel offsets (projection − detection) of the points from the pose's
// projection of the axis points k·spacing_mm from the tip (k = the point's
// number); false when one lies behind the camera.
bool PointOffsetsPx(const CameraModel& camera, const PoseEstimate& pose, const std::vector<cv::Point2d>& points,
                    const std::vector<int>& point_index, double spacing_mm, std::vector<cv::Point2d>* offsets) {
  offsets->clear();
  for (size_t i = 0; i < points.size(); ++i) {
    const int k = point_index.empty() ? static_cast<int>(i) : point_index[i];
    const Eigen::Vector3d P = pose.tip_in_cam_mm + (k * spacing_mm) * pose.axis_in_cam;
    if (P.z() <= 1) return false;
    offsets->push_back(camera.Project(P) - points[i]);
  }
  return true;
}

// Beyond the paper: the pose from the edges alone gets its tilt toward the
// camera from the two lines' small convergence (0.1° in one line tilts the
// axis by about 2° at 100 mm). Two other cues fix it more directly: points at
// a known spacing (their foreshortening) and the incision point that the
// shaft pivots about (IncisionEstimator: the direction tip -> incision).
// Least squares over the four edge-line ends, moved across their lines, and
// the junction, moved along the shaft: each move costs (δ / σ)²
// (fuse_edges_sigma_px, fuse_junction_sigma_px), each point (its reprojection
// error / fuse_points_sigma_px)² when `spacing_mm` > 0, the axis (its angle to
// the incision direction / that prior's σ)² when `incision` is given; the
// pose stays the exact two-plane solution of the moved lines and junction.
// Gauss-Newton with numeric derivatives (5 unknowns, 5 + 2 per point + 3
// residuals; about 60 pose evaluations).
struct FuseStart {
  ImageSegment left, right;
  cv::Point2d junction_px;
};
// Fits from `start` (the searched lines and junction) and writes the moved
// lines, junction and pose into *r. With `incision` given but no direction
// for the current tip, it changes nothing. Returns the fit's final cost (the
// sum of the squared residuals, each in units of its σ; -1: no fit).
double FusePose(const CameraModel& camera, const PoseEstimator& pose_estimator, const std::vector<cv::Point2d>& points,
                const std::vector<int>& point_index, double spacing_mm, const IncisionEstimator* incision,
                const GeometryPipelineOptions& o, const FuseStart& start, GeometryResult* r) {
  using Vec5 = Eigen::Matrix<double, 5, 1>;
  const ImageSegment l0 = start.left, r0 = start.right;
  const cv::Point2d j0 = start.junction_px;
  auto unit = [](cv::Point2d d) { return d * (1.0 / cv::norm(d)); };
  const cv::Point2d ul = unit(l0.base_px - l0.tip_px), ur = unit(r0.base_px - r0.tip_px);
  const cv::Point2d nl(-ul.y, ul.x), nr(-ur.y, ur.x), along = unit(ul + ur);
  const int n_points = spacing_mm > 0 ? static_cast<int>(points.size()) : 0;
  Eigen::Vector3d prior_axis;
  double prior_sigma_rad = 0;
  if (incision) {
    double sigma_deg = 0;
    if (!incision->DirectionFrom(r->pose.tip_in_cam_mm, &prior_axis, &sigma_deg) || !(sigma_deg > 0)) return -1;
    prior_sigma_rad = sigma_deg * M_PI / 180;
  }
  if (n_points == 0 && !incision) return -1;
  const int n_res = 5 + 2 * n_points + (incision ? 3 : 0);
  // Unknowns: the four line ends' moves across their lines and the
  // junction's move along the shaft (the tip module's uncertainty, which the
  // points would otherwise push into depth and tilt), all in px.
  auto apply = [&](const Vec5& d, ImageSegment* l, ImageSegment* rr, cv::Point2d* j) {
    *l = {l0.tip_px + d[0] * nl, l0.base_px + d[1] * nl};
    *rr = {r0.tip_px + d[2] * nr, r0.base_px + d[3] * nr};
    *j = j0 + d[4] * along;
  };
  std::vector<cv::Point2d> offsets;
  auto evaluate = [&](const Vec5& d, Eigen::VectorXd* res, PoseEstimate* pose) {
    ImageSegment l, rr;
    cv::Point2d j;
    apply(d, &l, &rr, &j);
    *pose = pose_estimator.Process({l, rr, j}, camera);
    if (!pose->ok) return false;
    res->resize(n_res);
    for (int i = 0; i < 4; ++i) (*res)[i] = d[i] / o.fuse_edges_sigma_px;
    (*res)[4] = d[4] / o.fuse_junction_sigma_px;
    if (n_points > 0) {
      if (!PointOffsetsPx(camera, *pose, points, point_index, spacing_mm, &offsets)) return false;
      for (size_t i = 0; i < offsets.size(); ++i) {
        (*res)[5 + 2 * i] = offsets[i].x / o.fuse_points_sigma_px;
        (*res)[6 + 2 * i] = offsets[i].y / o.fuse_points_sigma_px;
      }
    }
    if (incision) {
      // "The axis line passes through the incision": the direction from
      // this pose's tip, which moves too, so the prior informs the tip as
      // well. (Held at the direction from the unfused tip, the benchmark
      // came out the same: 0.763° against 0.761°, 0.400 against 0.399 mm.)
      const Eigen::Vector3d u = (incision->incision_in_cam_mm() - pose->tip_in_cam_mm).normalized();
      res->tail<3>() = (pose->axis_in_cam - u) / prior_sigma_rad;
    }
    return true;
  };
  Vec5 delta = Vec5::Zero();
  Eigen::VectorXd res, trial_res;
  PoseEstimate pose, trial_pose;
  if (!evaluate(delta, &res, &pose)) return -1;
  for (int it = 0; it < 10; ++it) {
    Eigen::MatrixXd J(n_res, 5);
    constexpr double kH = 1e-3;  // px
    for (int c = 0; c < 5; ++c) {
      Vec5 d = delta;
      d[c] += kH;
      Eigen::VectorXd rc;
      PoseEstimate pc;
      if (!evaluate(d, &rc, &pc)) return -1;
      J.col(c) = (rc - res) / kH;
    }
    const Vec5 step = (J.transpose() * J).ldlt().solve(-J.transpose() * res);
    if (!step.allFinite()) break;
    double scale = 1.0;
    bool improved = false;
    for (int tries = 0; tries < 6; ++tries, scale *= 0.5) {
      improved = evaluate(delta + scale * step, &trial_res, &trial_pose) && trial_res.squaredNorm() < res.squaredNorm();
      if (improved) break;
    }
    if (!improved) break;
    delta += scale * step;
    res = trial_res;
    pose = trial_pose;
    if (scale * step.norm() < 1e-3) break;
  }
  apply(delta, &r->edges.left, &r->edges.right, &r->tip.junction_px);
  r->pose = pose;
  r->incision_prior_used = incision != nullptr;
  if (n_points > 0) {
    double sum = 0;
    for (int i = 5; i < 5 + 2 * n_points; ++i) sum += res[i] * res[i];
    r->point_residual_px = o.fuse_points_sigma_px * std::sqrt(sum / n_points);
  }
  return res.squaredNorm();
}

// How well a pair's pose fits the incision prior: the cost of FusePose with
// the prior alone (the lines and junction free to move by their σ, the axis'
// angle to the incision in the prior's), a sum of squares; kNoIncisionFit
// when there is none (no direction at the pose's tip, or the fit failed).
// `*angle_deg`: the unfused axis' angle to the incision. (That angle alone
// misjudges right pairs: the edges-alone tilt is noisy, 0.1° in one line
// tilting the axis by about 2°, which the fit absorbs cheaply.)
constexpr double kNoIncisionFit = 1e18;
double IncisionFitCost(const GeometryPipelineOptions& o, const PoseEstimator& pose_estimator, const CameraModel& camera,
                       const ImageSegment& left, const ImageSegment& right, const cv::Point2d& junction_px,
                       const PoseEstimate& pose, const GeometryWork& w, double* angle_deg) {
  *angle_deg = 1e9;
  Eigen::Vector3d u;
  double sigma_deg;
  if (!pose.ok || !w.incision->DirectionFrom(pose.tip_in_cam_mm, &u, &sigma_deg)) return kNoIncisionFit;
  *angle_deg = std::acos(std::clamp(pose.axis_in_cam.dot(u), -1.0, 1.0)) * 180 / M_PI;
  GeometryResult scratch;
  scratch.pose = pose;
  const double cost = FusePose(camera, pose_estimator, w.points, w.point_index, 0.0, w.incision, o,
                               FuseStart{left, right, junction_px}, &scratch);
  return cost >= 0 ? cost : kNoIncisionFit;
}

// The candidates of the pair's recheck by the incision (in GeometryTipPoseStage):
// the search again, now keeping its runners-up (the edge stage kept none
// without the spacing: most frames never need them), at the floor that stage
// ended with; and each side of every pair (the chosen one too) with its
// mirror image about the points' line: where one side has no edge at all (a
// light shaft on a light floor), no searched pair holds it.
std::vector<std::pair<ImageSegment, ImageSegment>> RecheckCandidates(const GeometryPipelineOptions& o,
                                                                     const GeometryWork& w) {
  EdgeSearchOptions edge_options = o.edges;
  if (edge_options.max_alternatives <= 0) edge_options.max_alternatives = EdgeSearchOptions().max_alternatives;
  const EdgeSearchResult again =
      EdgeDetector(edge_options).Process(w.contour.edges, w.points, w.grey, w.edge_min_width_px);
  if (!again.ok) return {};
  std::vector<std::pair<ImageSegment, ImageSegment>> candidates = again.alternatives;
  std::vector<std::pair<ImageSegment, ImageSegment>> sources = {{w.result.edges.left, w.result.edges.right}};
  sources.insert(sources.end(), again.alternatives.begin(), again.alternatives.end());
  const auto mirrored = EdgeDetector(o.edges).MirrorPairs(sources, w.points, w.grey);
  candidates.insert(candidates.end(), mirrored.begin(), mirrored.end());
  return candidates;
}
}  // namespace

bool GeometryTipPoseStage(const CameraModel& camera, const GeometryPipelineOptions& o, GeometryWork* w) {
  GeometryResult& r = w->result;
  const auto& points = w->points;
  const auto& point_index = w->point_index;
  const double spacing_mm = w->spacing_mm;
  const cv::Mat& grey = w->grey;
  const TipDetector tip_detector(o.tip);
  const PoseEstimator pose_estimator(o.pose);
  // Tip and pose for one edge pair; `residual_px` = RMS distance between the
  // detected points and the pose's projection of points k·spacing along the axis.
  // Stage times add up over all the pairs tried.
  auto solve = [&](const ImageSegment& left, const ImageSegment& right, TipDetectionResult* tip, PoseEstimate* pose,
                   double* residual_px) {
    const auto a = Clock::now();
    *tip = tip_detector.Process(grey, left, right);
    const auto b = Clock::now();
    r.tip_ms += Ms(a, b);
    if (!tip->ok) return false;
    *pose = pose_estimator.Process({left, right, tip->junction_px}, camera);
    r.pose_ms += Ms(b, Clock::now());
    if (!pose->ok) return false;
    *residual_px = 0;
    if (spacing_mm > 0) {
      std::vector<cv::Point2d> offsets;
      if (!PointOffsetsPx(camera, *pose, points, point_index, spacing_mm, &offsets)) return false;
      double sum = 0;
      for (const cv::Point2d& e : offsets) sum += e.dot(e);
      *residual_px = std::sqrt(sum / points.size());
    }
    return true;
  };
  // Makes `pair`, solved into `tip` and `pose`, the frame's result.
  auto keep = [&](const std::pair<ImageSegment, ImageSegment>& pair, const TipDetectionResult& tip,
                  const PoseEstimate& pose, double residual_px, bool mirrored) {
    r.edges.left = pair.first;
    r.edges.right = pair.second;
    r.tip = tip;
    r.pose = pose;
    r.point_residual_px = residual_px;
    r.mirrored_pair = mirrored;
  };
  // Solves `pair` and keeps it when it reprojects the points better than *best.
  auto take_if_better = [&](const std::pair<ImageSegment, ImageSegment>& pair, bool mirrored, double* best) {
    TipDetectionResult tip;
    PoseEstimate pose;
    double res;
    if (!solve(pair.first, pair.second, &tip, &pose, &res) || res >= *best) return;
    *best = res;
    keep(pair, tip, pose, res, mirrored);
  };
  // The search's own pair and runners-up, the sources of the mirror retry.
  std::vector<std::pair<ImageSegment, ImageSegment>> searched = {{r.edges.left, r.edges.right}};
  searched.insert(searched.end(), r.edges.alternatives.begin(), r.edges.alternatives.end());
  double residual = -1;
  const bool primary_ok = solve(r.edges.left, r.edges.right, &r.tip, &r.pose, &residual);
  if (primary_ok && spacing_mm > 0) r.point_residual_px = residual;
  if (o.choose_pair_by_points && spacing_mm > 0 && !r.edges.alternatives.empty()) {
    double best = primary_ok ? residual : 1e18;
    for (const auto& alt : r.edges.alternatives) take_if_better(alt, false, &best);
  }
  if (spacing_mm > 0 && o.mirror_retry_residual_px > 0 &&
      !(r.tip.ok && r.pose.ok && r.point_residual_px <= o.mirror_retry_residual_px)) {
    // Built and refined only here, when needed (edge-stage work: its time
    // counts to the edges).
    const auto t = Clock::now();
    const auto mirrored = EdgeDetector(o.edges).MirrorPairs(searched, points, grey);
    r.edges_ms += Ms(t, Clock::now());
    double best = r.tip.ok && r.pose.ok && r.point_residual_px >= 0 ? r.point_residual_px : 1e18;
    for (const auto& pair : mirrored) take_if_better(pair, true, &best);
  }
  if (spacing_mm <= 0 && o.mirror_asymmetry_px > 0 && o.incision.prior_sigma_deg > 0 && w->incision &&
      w->incision->has_estimate() && points.size() >= 2) {
    // Without the spacing: a pair whose midline strays from the points'
    // line (or that gives no pose) may have taken a shadow's border for a
    // side that has no edge. Its mirror candidates are judged by the
    // incision prior.
    const double asym = EdgeDetector::MidlineOffsetPx(r.edges.left, r.edges.right, points);
    auto prior_angle = [&](const PoseEstimate& pose) {
      Eigen::Vector3d u;
      double sigma;
      if (!w->incision->DirectionFrom(pose.tip_in_cam_mm, &u, &sigma)) return 1e9;
      return std::acos(std::clamp(pose.axis_in_cam.dot(u), -1.0, 1.0)) * 180 / M_PI;
    };
    const bool primary_ok = r.tip.ok && r.pose.ok;
    double best = primary_ok ? prior_angle(r.pose) : 1e18;
    if (!primary_ok || (asym > o.mirror_asymmetry_px && best < 1e9)) {
      const auto t = Clock::now();
      const auto mirrored = EdgeDetector(o.edges).MirrorPairs({{r.edges.left, r.edges.right}}, points, grey);
      r.edges_ms += Ms(t, Clock::now());
      best -= o.mirror_prior_margin_deg;
      for (const auto& pair : mirrored) {
        TipDetectionResult tip;
        PoseEstimate pose;
        double unused;
        if (!solve(pair.first, pair.second, &tip, &pose, &unused)) continue;
        const double a = prior_angle(pose);
        if (a >= best || a >= 1e9) continue;
        best = a;
        keep(pair, tip, pose, r.point_residual_px, true);
      }
    }
  }
  if (spacing_mm <= 0 && (o.incision_pair_recheck_cost > 0 || o.max_pose_incision_cost > 0) && w->incision &&
      w->incision->has_estimate() && r.tip.ok && r.pose.ok) {
    // GeometryPipelineOptions::incision_pair_recheck_cost: after every rule
    // above (the mirror by asymmetry, the more specific remedy, first), on
    // this stage's thread, which holds the incision estimate (the tracker
    // learns it on its pose thread and gives that thread an edge refiner of
    // its own, GeometryWork::edge_refiner).
    double angle;
    const double primary_cost = IncisionFitCost(o, pose_estimator, camera, r.edges.left, r.edges.right,
                                                r.tip.junction_px, r.pose, *w, &angle);
    // A pose at whose tip the estimate gives no direction (the tip within
    // IncisionOptions::min_distance_mm of it, or the estimate too loose
    // there) or that the prior cannot be fused with is not judged: neither
    // rechecked nor withheld. Judged as infinitely costly, it was withheld
    // as "at odds" with a prior that had nothing to say about it: on the
    // real in-vivo frames (a hand-held scope, where a poor estimate forms)
    // 29 of 43 withheld poses, most of them right (models/README.md). On the
    // generated test sets no pose's pair is unjudged.
    const bool judged = primary_cost != kNoIncisionFit;
    r.pair_incision_cost = judged ? primary_cost : -1;
    r.pair_incision_angle_deg = judged ? angle : -1;
    r.pose_incision_cost = r.pair_incision_cost;
    if (judged && o.incision_pair_recheck_cost > 0 && r.pair_incision_cost > o.incision_pair_recheck_cost) {
      const auto t = Clock::now();
      std::vector<std::pair<ImageSegment, ImageSegment>> candidates = RecheckCandidates(o, *w);
      r.edges_ms += Ms(t, Clock::now());  // edge-stage work, as the mirror retry's
      double best = std::min(o.incision_pair_recheck_cost, r.pair_incision_cost * o.incision_pair_cost_ratio);
      const double lowered_floor_px = o.width_floor_mask_fallback * w->mask_width_px;
      const double candidate_floor_px =
          lowered_floor_px > 0 ? std::min(w->edge_min_width_px, lowered_floor_px) : w->edge_min_width_px;
      // A width floor holds for every candidate (a side mirrored about a
      // line near it makes a narrow pair, a pose far too deep that a loose
      // prior at that distance barely judges): the search's, or the mask's
      // lowered one (width_floor_mask_fallback) where that is lower, since
      // on a steep view the mask overstates the width. And no pair whose
      // midline strays from the points' line (second_chance_asymmetry_px):
      // the points lie on the projected axis, so such a pair has a side that
      // is not the shaft's, and a wrong width can still fit the prior (the
      // incision fixes the tilt for each depth, not the depth: selection
      // set, a side 25 px inside, 90 mm too deep, cost under 25). Checked
      // after the refiner: checked before it too, to spare it the hopeless
      // ones, it lost candidates that it would have put on the silhouette.
      auto admissible = [&](const std::pair<ImageSegment, ImageSegment>& p) {
        return EdgeDetector::PairWidthPx(p.first, p.second, points) >= candidate_floor_px &&
               !(o.second_chance_asymmetry_px > 0 &&
                 EdgeDetector::MidlineOffsetPx(p.first, p.second, points) > o.second_chance_asymmetry_px);
      };
      // Refining a candidate costs a network run per side (about 1.5 ms
      // each, and the search plus its mirrors give up to ~47): the
      // candidates are ranked by their fit as searched, and only the best
      // kMaxRefined are refined and judged again.
      constexpr size_t kMaxRefined = 4;
      // A candidate solved and scored: false when it gives no pose.
      auto solve_and_fit = [&](const std::pair<ImageSegment, ImageSegment>& p, TipDetectionResult* tip,
                               PoseEstimate* pose, double* cost) {
        double unused;
        if (!solve(p.first, p.second, tip, pose, &unused)) return false;
        *cost = IncisionFitCost(o, pose_estimator, camera, p.first, p.second, tip->junction_px, *pose, *w, &angle);
        return true;
      };
      if (w->edge_refiner && candidates.size() > kMaxRefined) {
        std::vector<std::pair<double, size_t>> ranked;
        for (size_t i = 0; i < candidates.size(); ++i) {
          TipDetectionResult tip;
          PoseEstimate pose;
          double cost;
          if (solve_and_fit(candidates[i], &tip, &pose, &cost)) ranked.emplace_back(cost, i);
        }
        std::sort(ranked.begin(), ranked.end());
        std::vector<std::pair<ImageSegment, ImageSegment>> kept;
        for (size_t k = 0; k < std::min(kMaxRefined, ranked.size()); ++k) kept.push_back(candidates[ranked[k].second]);
        candidates = std::move(kept);
      }
      for (auto pair : candidates) {
        EdgeRefinement refinement;
        if (w->edge_refiner && !w->bgr.empty()) {
          const auto searched = pair;
          const auto t_refine = Clock::now();
          refinement = w->edge_refiner->Refine(w->bgr, &pair.first, &pair.second, &camera);
          r.edges_ms += Ms(t_refine, Clock::now());
          if ((refinement.moved[0] || refinement.moved[1]) &&
              EdgeDetector::RefinedPairImplausible(searched.first, searched.second, pair.first, pair.second, points,
                                                   w->edge_spacing_floor_px))
            continue;
        }
        if (!admissible(pair)) continue;
        TipDetectionResult tip;
        PoseEstimate pose;
        double cost;
        if (!solve_and_fit(pair, &tip, &pose, &cost) || !(cost < best)) continue;
        best = cost;
        keep(pair, tip, pose, r.point_residual_px, false);
        r.edge_refinement = refinement;
        r.pair_chosen_by_incision = true;
        r.pose_incision_cost = cost;
      }
    }
  }
  if (!r.tip.ok) {
    r.failed_stage = "tip";
    r.reason = r.tip.reason;
    return false;
  }
  if (!r.pose.ok) {
    r.failed_stage = "pose";
    r.reason = r.pose.reason;
    return false;
  }
  const bool can_fuse = o.fuse_edges_sigma_px > 0 && o.fuse_junction_sigma_px > 0;
  const double fuse_spacing_mm = can_fuse && o.fuse_points_sigma_px > 0 ? spacing_mm : 0.0;
  const FuseStart searched_lines{r.edges.left, r.edges.right, r.tip.junction_px};
  if (fuse_spacing_mm > 0)
    FusePose(camera, pose_estimator, points, point_index, fuse_spacing_mm, nullptr, o, searched_lines, &r);
  // What the incision estimator learns from: the best pose without the
  // prior (one shaped by it would only confirm itself). Fed the edges-alone
  // poses instead, it placed the benchmark's incision closer (1.8 mm
  // against 9.4, mostly along the shafts, where it matters little), but the
  // fused orientation came out worse (0.76° against 0.61° mean; depth 0.40
  // against 0.47 mm).
  r.pose_without_prior = r.pose;
  if (r.pair_chosen_by_incision) r.pose_without_prior.ok = false;
  if (o.max_pose_incision_cost > 0 && r.pose_incision_cost > o.max_pose_incision_cost) {
    // Withheld, but learned from as every other pose without the prior:
    // were it not, a trocar that moved would leave every new pose at odds
    // with the old estimate, and none would ever reset it.
    r.rejected_by_incision = true;
    r.failed_stage = "pose";
    char why[120];
    std::snprintf(why, sizeof(why), "pose at odds with the incision (its pair's cost %.0f > %.0f)", r.pose_incision_cost,
                  o.max_pose_incision_cost);
    r.reason = why;
    r.pose.ok = false;
    return false;
  }
  // One joint fit from the searched lines: points (if any) and prior together.
  if (can_fuse && w->incision && o.incision.prior_sigma_deg > 0)
    FusePose(camera, pose_estimator, points, point_index, fuse_spacing_mm, w->incision, o, searched_lines, &r);
  if (o.max_point_residual_px > 0 && r.point_residual_px > o.max_point_residual_px) {
    r.failed_stage = "pose";
    r.reason = "pose inconsistent with the shaft points (reprojection " + std::to_string(r.point_residual_px) + " px)";
    r.pose.ok = false;
    r.pose_without_prior.ok = false;  // not learned from
    return false;
  }
  r.ok = true;
  return true;
}

namespace {
// How far inside the frame's border a point clipped onto it is placed (px):
// the edge search's windows reach 4-5 px around each sample.
constexpr double kReflectClipInsetPx = 4.0;
// The shortest pair, in its own widths, that a retry from a clipped point
// accepts (GeometryReflectRetry).
constexpr double kClippedMinLengthWidths = 1.5;
// The largest incision cost (GeometryResult::pose_incision_cost) that such
// a retry's pose may have.
constexpr double kClippedMaxIncisionCost = 5.0;
// The narrowest pair, in the detector's mask widths, that such a retry
// accepts.
constexpr double kClippedMinMaskWidths = 1.0;

// Where the segment from `inside` (in the frame) toward `outside` leaves the
// frame shrunk by `inset_px` on every side: `inside` + t (`outside` − `inside`)
// with the largest t in [0, 1] that stays in it. By hand because
// cv::clipLine takes integer points, and the search starts from this one.
cv::Point2d ClipRayToFrame(const cv::Point2d& inside, const cv::Point2d& outside, const cv::Size& frame,
                           double inset_px) {
  const cv::Point2d d = outside - inside;
  const double lo[2] = {inset_px, inset_px};
  const double hi[2] = {frame.width - 1 - inset_px, frame.height - 1 - inset_px};
  const double a[2] = {inside.x, inside.y}, v[2] = {d.x, d.y};
  double t = 1.0;
  for (int k = 0; k < 2; ++k) {
    if (v[k] > 0 && a[k] + t * v[k] > hi[k]) t = std::max(0.0, (hi[k] - a[k]) / v[k]);
    if (v[k] < 0 && a[k] + t * v[k] < lo[k]) t = std::max(0.0, (lo[k] - a[k]) / v[k]);
  }
  return inside + t * d;
}

void RunGeometryInto(const cv::Mat& bgr, const std::vector<cv::Point2d>& points, const CameraModel& camera,
                     const GeometryPipelineOptions& o, const std::vector<int>& point_index, double spacing_mm,
                     const ShaftMaskView& shaft_mask, const IncisionEstimator* incision, EdgeRefiner* edge_refiner,
                     GeometryWork* w) {
  w->points = points;
  w->incision = incision;
  w->edge_refiner = edge_refiner;
  w->camera = &camera;
  w->point_index = point_index;
  w->spacing_mm = spacing_mm;
  if (GeometryContourStage(bgr, shaft_mask, o, w) && GeometryEdgeStage(o, w) && GeometryTipPoseStage(camera, o, w))
    return;
  GeometryReflectRetry(bgr, shaft_mask, camera, o, edge_refiner, w);
}
}  // namespace

bool GeometryReflectRetry(const cv::Mat& bgr, const ShaftMaskView& shaft_mask, const CameraModel& camera,
                          const GeometryPipelineOptions& o, EdgeRefiner* edge_refiner, GeometryWork* w) {
  // Only a tip stage that found no junction: a pair that ends at none ran
  // off the shaft's end (in vivo, of the frames whose edge stage failed
  // instead, the retry gave one good pose in three).
  if (!o.reflect_retry || w->result.failed_stage != "tip" || w->points.size() < 2 ||
      !(w->point_index.empty() || w->point_index[0] == 0))
    return false;
  // Folded onto the side of point 1 that holds the fewer points: the
  // detector may put point 2 on the shaft and points 3-5 on a long head
  // (in vivo), and the search then follows the majority off the shaft.
  // Points on one side are all reflected. A reflected point outside the
  // frame ends the list (the points must stay ordered from the tip).
  const std::vector<cv::Point2d>& pts = w->points;
  cv::Point2d majority(0, 0);
  for (size_t i = 1; i < pts.size(); ++i) majority += pts[i] - pts[0];
  GeometryWork g;
  g.points = {pts[0]};
  g.point_index = {0};
  g.spacing_mm = w->spacing_mm;
  bool clipped = false;
  for (size_t i = 1; i < pts.size(); ++i) {
    const cv::Point2d d = pts[i] - pts[0];
    const cv::Point2d q = d.dot(majority) > 0 ? pts[0] - d : pts[i];
    if (q.x < 0 || q.y < 0 || q.x > bgr.cols - 1 || q.y > bgr.rows - 1) {
      // The first reflected point already outside: a shaft that leaves the
      // frame within one point spacing of the tip (a scope close to the
      // tool; the head then looks longer than the shaft's visible part, and
      // the detector's points followed the head). The direction still
      // holds, so the search runs from point 1 to where that direction
      // leaves the frame, without the points' spacing (the point there is
      // not at its index's distance). Measured on configs/
      // detector-test-close.yaml: docs/geometry-pipeline.md, "Close to the
      // scope".
      if (g.points.size() == 1) {
        const cv::Point2d p = ClipRayToFrame(pts[0], q, bgr.size(), kReflectClipInsetPx);
        if (cv::norm(p - pts[0]) >= o.edges.min_length_px) {
          g.points.push_back(p);
          g.point_index.push_back(w->point_index.empty() ? static_cast<int>(i) : w->point_index[i]);
          g.spacing_mm = 0;
          clipped = true;
        }
      }
      break;
    }
    g.points.push_back(q);
    g.point_index.push_back(w->point_index.empty() ? static_cast<int>(i) : w->point_index[i]);
  }
  if (g.points.size() < 2) return false;
  // A pose from a clipped point stands only where the incision confirms it
  // (below): without an estimate yet, the stages need not run.
  if (clipped && !(w->incision && w->incision->has_estimate())) return false;
  g.incision = w->incision;
  g.edge_refiner = edge_refiner;
  g.camera = &camera;
  // A pair from a clipped point that is shorter than kClippedMinLengthWidths
  // of its widths does not hold the axis: with neither the points' spacing
  // nor a longer stretch of shaft to steady it, such poses were mostly tens
  // of mm off (three close-up sets, configs/detector-test-close.yaml and two
  // other seeds of it: 10 of the 12 such poses 5-104 mm or more than 5° off).
  auto clipped_pair_refused = [&] {
    if (!clipped) return false;
    const double length_px = cv::norm(g.result.edges.left.base_px - g.result.edges.left.tip_px);
    const double width_px = EdgeDetector::PairWidthPx(g.result.edges.left, g.result.edges.right, g.points);
    const auto px = [](double v) { return std::to_string(static_cast<int>(std::lround(v))); };
    if (length_px < kClippedMinLengthWidths * width_px) {
      g.result.reason = "too little of the shaft in view to hold its axis (the pair " + px(length_px) + " px long, " +
                        px(width_px) + " px wide)";
    } else if (g.mask_width_px > 0 && width_px < kClippedMinMaskWidths * g.mask_width_px) {
      // The detector's mask, at its low resolution, comes out narrower than
      // a shaft this close (its right poses: pairs 1.2-1.7x the mask), so a
      // pair narrower than the mask lies inside the shaft, on the head's or
      // the highlight's edges (four close-up sets, without the checks: 8 of
      // the 19 wrong poses this path added, 0.49-0.96x; none of the 39
      // right ones).
      g.result.reason = "the pair (" + px(width_px) + " px) is narrower than the detector's shaft mask (" +
                        px(g.mask_width_px) + " px)";
    } else {
      return false;
    }
    g.result.edges.ok = false;
    g.result.failed_stage = "edges";
    return true;
  };
  // And its pose must fit the incision closely: without the points'
  // spacing the incision is the one check on it that the frame's own
  // edges do not give. On the same sets, of the 32 longer pairs' poses the
  // 23 fitting at a cost of at most 4.7 were all within 0.36 mm and 2.5°;
  // of the 4 above 6, three were 15-184 mm off. Before the run has an
  // incision estimate (its first poses) there is no check, and two of the
  // five such poses were 11° and 52° off. A fourth seed, made after these
  // were chosen, still let one pose 113 mm off through, which the mask
  // check above now refuses (docs/geometry-pipeline.md, "Close to the
  // scope").
  auto clipped_pose_unchecked = [&] {
    if (!clipped) return false;
    if (g.result.incision_prior_used && g.result.pose_incision_cost >= 0 &&
        g.result.pose_incision_cost <= kClippedMaxIncisionCost)
      return false;
    g.result.ok = false;
    g.result.pose.ok = false;
    g.result.failed_stage = "pose";
    g.result.reason = "a pose from a clipped point that the incision does not confirm";
    return true;
  };
  const bool ok = GeometryContourStage(bgr, shaft_mask, o, &g) && GeometryEdgeStage(o, &g) &&
                  !clipped_pair_refused() && GeometryTipPoseStage(camera, o, &g) && !clipped_pose_unchecked();
  // The result that stands (the retry's pose, or else the frame's own
  // failure) carries both runs' stage times.
  GeometryResult& kept = ok ? g.result : w->result;
  const GeometryResult& other = ok ? w->result : g.result;
  kept.contour_ms += other.contour_ms;
  kept.edges_ms += other.edges_ms;
  kept.tip_ms += other.tip_ms;
  kept.pose_ms += other.pose_ms;
  if (!ok) return false;
  g.result.points_reflected = true;
  *w = std::move(g);
  return true;
}

GeometryResult RunGeometry(const cv::Mat& bgr, const std::vector<cv::Point2d>& points, const CameraModel& camera,
                           const GeometryPipelineOptions& o, const std::vector<int>& point_index, double spacing_mm,
                           const ShaftMaskView& shaft_mask, const IncisionEstimator* incision,
                           EdgeRefiner* edge_refiner) {
  GeometryWork w;
  RunGeometryInto(bgr, points, camera, o, point_index, spacing_mm, shaft_mask, incision, edge_refiner, &w);
  return w.result;
}

Json Evaluate(const Dataset& data, const EvalOptions& eval, const GeometryPipelineOptions& pipe, const std::string& out_dir,
              bool show_progress) {
  eval.Check();
  pipe.Check();
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) throw InputError("cannot create '" + out_dir + "': " + ec.message());
  std::vector<const GroundTruthRow*> rows;
  for (const auto& r : data.rows())
    if (eval.camera < 0 || r.camera == eval.camera) rows.push_back(&r);
  if (eval.max_frames > 0 && static_cast<int>(rows.size()) > eval.max_frames) {
    // Spread the subset over the whole dataset (every path and background).
    std::vector<const GroundTruthRow*> sub;
    for (int i = 0; i < eval.max_frames; ++i) sub.push_back(rows[static_cast<size_t>(i) * rows.size() / eval.max_frames]);
    rows = sub;
  }
  if (rows.empty()) throw InputError("no frames to evaluate (check --camera)");
  // Scopes narrower than the working width are evaluated as the tracker
  // runs them: frames upscaled, camera and ground-truth pixels with them
  // (camera/working_resolution.h); pixel errors are then working pixels.
  std::vector<WorkingResolution> works;
  for (const CameraModel& c : data.cameras()) works.emplace_back(c, eval.min_working_width_px);
  auto work_of = [&](const GroundTruthRow& gt) -> const WorkingResolution& {
    return works.at(static_cast<size_t>(gt.camera));
  };
  std::vector<GroundTruthRow> scaled_rows;
  scaled_rows.reserve(rows.size());  // rows point into it: no reallocation
  for (const GroundTruthRow*& r : rows) {
    const WorkingResolution& w = work_of(*r);
    if (!w.scaled()) continue;
    GroundTruthRow g = *r;
    for (ShaftPoint2d& q : g.points) {
      const cv::Point2d m = w.ToWorking({q.u_px, q.v_px});
      q.u_px = m.x, q.v_px = m.y;
    }
    for (EdgeLine2d* e : {&g.edge_left, &g.edge_right}) {
      const cv::Point2d a = w.ToWorking({e->u0_px, e->v0_px}), b = w.ToWorking({e->u1_px, e->v1_px});
      e->u0_px = a.x, e->v0_px = a.y, e->u1_px = b.x, e->v1_px = b.y;
    }
    scaled_rows.push_back(std::move(g));
    r = &scaled_rows.back();
  }
  // One detector per scope: a learned detector remembers the last frame's
  // point 1 (the jump recheck, DetectorOptions::recheck_jump_fraction), and
  // that memory belongs to one scope's stream of frames, as in the tracker.
  // The rows interleave the scopes (frame 0 of each, then frame 1, ...), so
  // one shared detector compared each frame with another scope's and
  // rechecked nearly all of them (the selection set: 430 of 480 frames).
  // Each pass over the rows starts their streams afresh (reset_detectors),
  // so every pass sees what the first did.
  DetectorOptions detector_options = eval.detector_options;
  detector_options.model = eval.detector;
  detector_options.compute_mask = false;  // the width bound and the segmentation contour read mask_logits
  const bool detector = eval.detector != "oracle";
  std::string detector_description;
  std::unique_ptr<PixelDetector> first_detector;  // made (and checked) up front: bad options fail before any frame
  std::map<int, std::unique_ptr<PixelDetector>> scope_detectors;
  if (detector) {
    first_detector = MakePixelDetector(detector_options);
    CheckDetectorForContour(pipe.contour, *first_detector);
    detector_description = first_detector->Describe();
  } else if (pipe.contour.variant == ContourVariant::kSegmentation) {
    throw InputError("--contour segmentation needs a learned detector's mask (--detector model or PATH.onnx); "
                     "with the oracle use --contour mask");
  }
  // The edge refiner per scope: frames upscaled enough to the working width
  // get the small-frame model (EdgeRefinerOptions::small_frame_model); one
  // instance per model, shared by the scopes that use it.
  std::map<std::string, std::unique_ptr<EdgeRefiner>> edge_refiners;
  std::vector<EdgeRefiner*> scope_edge_refiner;
  for (const WorkingResolution& w : works) {
    const EdgeRefinerOptions o = pipe.edge_refiner.ForUpscale(w.scale_x());
    auto it = edge_refiners.find(o.model);
    if (it == edge_refiners.end()) it = edge_refiners.emplace(o.model, MakeEdgeRefiner(o)).first;
    scope_edge_refiner.push_back(it->second.get());
  }
  auto edge_refiner_of = [&](const GroundTruthRow& gt) { return scope_edge_refiner.at(static_cast<size_t>(gt.camera)); };
  int frames_small_frame_refiner = 0;  // measured frames whose scope uses the small-frame model
  ContourDetector::WarmUp();  // so that the first frame's contour time is its own
  // Table 2 (pixel error per point) and Table 3 (detection rate per
  // background x path) of the paper, and false positives on tool-free frames.
  std::vector<double> point_err[5];
  std::map<std::string, std::pair<int, int>> detected_by_layout;  // "background/path" -> (detected, with tool)
  int frames_with_tool = 0, frames_detected = 0, frames_tool_free = 0, false_positives = 0, several_instruments = 0;
  std::ostringstream csv;
  csv << "frame,camera,background,path,fully_visible,status,failed_stage,reason,gt_x_mm,gt_y_mm,gt_z_mm,est_x_mm,est_y_mm,"
         "est_z_mm,err_x_mm,err_y_mm,err_z_mm,err_mm,orientation_err_deg,point_residual_px,detect_ms,contour_ms,edges_ms,tip_ms,"
         "pose_ms,points_found,p1_err_px,p2_err_px,p3_err_px,p4_err_px,p5_err_px,left_edge_err_px,right_edge_err_px,"
         "edge_angle_err_deg,err_along_axis_mm,gt_axis_x,gt_axis_y,gt_axis_z,est_axis_x,est_axis_y,est_axis_z,incision_prior,tip_reprojection_px,"
         "width_err_tip_px,width_err_base_px,pair_length_px,mask_width_px,pair_width_px,pair_incision_cost,pair_incision_angle_deg,"
         "pose_incision_cost,pose_p2_err_px,pose_p3_err_px,pose_p4_err_px,pose_p5_err_px,pose_p5_along_px\n";
  std::vector<double> ex, ey, ez, ee, eo, t_det, t_con, t_edg, t_tip, t_pose;
  std::array<std::vector<double>, 5> pose_point_px;
  int with_pose = 0, fully_visible = 0, fully_visible_with_pose = 0;
  std::map<std::string, int> failures;
  // Trajectory of the first sequence seen (one scope): ground truth and estimate.
  std::vector<double> traj_t, traj_gt[3], traj_est[3];
  const int traj_cam = rows.front()->camera, traj_seq = rows.front()->sequence;
  int debug_written = 0;
  std::map<int, IncisionEstimator> incisions;  // per scope
  std::map<int, Eigen::Vector3d> incision_truth;
  int frames_with_prior = 0;
  int sides_searched = 0, sides_refined = 0;  // edge pairs found ×2, and the sides the learned edge refiner moved
  int refinements_refused = 0;                // pairs the refiner left implausible (frames without a pair)
  int junctions = 0, junctions_rim_fitted = 0;  // the tip module's junctions, and those its rim fit placed
  int poses_reflected = 0;  // poses from the points folded through point 1 (GeometryReflectRetry)
  int poses_width_floor_lowered = 0;  // poses after the width floor fell (width_floor_mask_fallback)
  int poses_faint_edges = 0;          // poses from sides under edges.min_score (faint_edges_min_score)
  int poses_pair_by_incision = 0;     // poses from a runner-up pair chosen by the incision (incision_pair_recheck_cost)
  int poses_withheld_by_incision = 0;  // poses withheld for their fit to the incision (max_pose_incision_cost)
  // One frame's points: the learned detector's, or the ground truth's with
  // noise (seeded per frame, so a second pass over a frame sees the same).
  auto detect = [&](const GroundTruthRow& gt, const cv::Mat& bgr_in, PixelDetection* det_out, std::vector<cv::Point2d>* pts_out,
                    std::vector<int>* idx_out) {
    PixelDetection& det = *det_out;
    std::vector<cv::Point2d>& pts = *pts_out;
    std::vector<int>& idx = *idx_out;
    if (detector) {
      std::unique_ptr<PixelDetector>& scope_detector = scope_detectors[gt.camera];
      if (!scope_detector)
        scope_detector = first_detector ? std::move(first_detector) : MakePixelDetector(detector_options);
      // On the frame as read (`bgr` is its working-resolution copy), as the
      // tracker does: module 1 sees what it would without the upscaling.
      det = scope_detector->Detect(bgr_in);
      det.ToWorking(work_of(gt));
      det.PresentPoints(&pts, &idx);
    } else {
      Rng rng(MixSeed(eval.seed, gt.frame, gt.camera, 0x0AC1E));
      for (int k = 0; k < 5; ++k) {
        const double nx = eval.oracle_noise_px * rng.Normal(), ny = eval.oracle_noise_px * rng.Normal();
        const bool drop = k >= 2 && rng.Chance(eval.oracle_dropout);
        if (!gt.points[k].present || drop) continue;
        if (k > 0 && pts.empty()) break;  // point 1 absent: the oracle reports nothing usable
        det.points[k] = {{gt.points[k].u_px + nx, gt.points[k].v_px + ny}, 1.0, true};
        pts.push_back(det.points[k].px);
        idx.push_back(k);
      }
    }
  };
  auto reset_detectors = [&] {
    for (auto& [camera, d] : scope_detectors) d->ResetStream();
  };
  auto mask_for = [&](const GroundTruthRow& gt, const PixelDetection& det) {
    ShaftMaskView mask;
    if (pipe.contour.variant == ContourVariant::kSegmentation || pipe.mask_width_floor > 0)
      mask = ShaftMaskView(det.shaft_mask, det.mask_logits);
    if (pipe.contour.variant == ContourVariant::kMask) {
      if (gt.mask.empty()) throw InputError("--contour mask: dataset '" + data.dir() + "' has no masks");
      cv::Mat labels = cv::imread((fs::path(data.dir()) / gt.mask).string(), cv::IMREAD_UNCHANGED);
      if (labels.empty()) throw InputError("cannot read mask '" + gt.mask + "'");
      // The shaft only: its outline is the edge evidence.
      mask = ShaftMaskView(work_of(gt).Frame(labels, true) == 1);
    }
    return mask;
  };
  auto read_frame = [&](const GroundTruthRow& gt) {
    cv::Mat bgr = cv::imread((fs::path(data.dir()) / gt.image).string(), cv::IMREAD_COLOR);
    if (bgr.empty()) throw InputError("cannot read frame '" + gt.image + "' of dataset '" + data.dir() + "'");
    return bgr;
  };
  const double spacing_mm = pipe.use_point_spacing ? data.point_spacing_mm() : 0.0;
  // Offline (EvalOptions::incision_whole_run): a first pass learns each
  // scope's incision from all of its frames, as the causal loop below would
  // by its last frame; the measured pass then fuses every frame with that
  // estimate, the first frames too, and learns nothing more.
  const bool whole_run = eval.incision_whole_run && pipe.incision.prior_sigma_deg > 0;
  std::map<int, IncisionSchedule> schedules;  // per scope
  // Row i's prior as the measured pass gives it: the schedule's (whole run),
  // or the scope's causal estimator in `causal`, which *learner then points
  // at (the caller adds the frame's pose to it). Null when the prior is off.
  auto prior_for = [&](size_t i, std::map<int, IncisionEstimator>* causal,
                       IncisionEstimator** learner) -> const IncisionEstimator* {
    *learner = nullptr;
    if (pipe.incision.prior_sigma_deg <= 0) return nullptr;
    const int camera = rows[i]->camera;
    if (whole_run) return schedules.at(camera).For(static_cast<int64_t>(i));
    *learner = &causal->try_emplace(camera, pipe.incision).first->second;
    return *learner;
  };
  // A pass over every frame that scores nothing: each frame's pose with the
  // prior the measured pass gives it (a schedule's, or a fresh causal
  // estimator per scope); with `learn`, the poses without the prior are
  // recorded into it instead, each frame fused with its causal estimate.
  auto unscored_pass = [&](const char* label, std::map<int, IncisionSchedule>* learn,
                           std::vector<DepthSample>* samples) {
    std::map<int, IncisionEstimator> causal;
    reset_detectors();
    Progress pass_progress(label, static_cast<int64_t>(rows.size()), show_progress);
    for (size_t i = 0; i < rows.size(); ++i) {
      const GroundTruthRow* row = rows[i];
      const cv::Mat bgr_in = read_frame(*row), bgr = work_of(*row).Frame(bgr_in);
      std::vector<cv::Point2d> pts;
      std::vector<int> idx;
      PixelDetection det;
      detect(*row, bgr_in, &det, &pts, &idx);
      IncisionEstimator* causal_estimator = nullptr;
      IncisionSchedule* learning =
          learn ? &learn->try_emplace(row->camera, pipe.incision).first->second : nullptr;
      const IncisionEstimator* prior = learning ? &learning->causal() : prior_for(i, &causal, &causal_estimator);
      GeometryWork work;
      RunGeometryInto(bgr, pts, work_of(*row).camera(), pipe, idx, spacing_mm, mask_for(*row, det), prior,
                      edge_refiner_of(*row), &work);
      const GeometryResult& r = work.result;
      if (r.pose_without_prior.ok) {
        if (learning)
          learning->Add(static_cast<int64_t>(i), r.pose_without_prior.tip_in_cam_mm, r.pose_without_prior.axis_in_cam);
        if (causal_estimator) causal_estimator->Add(r.pose_without_prior.tip_in_cam_mm, r.pose_without_prior.axis_in_cam);
      }
      if (samples) (*samples)[i] = {row->time_s, row->sequence, r.ok, r.pose.tip_in_cam_mm};
      pass_progress.Update(static_cast<int64_t>(i + 1));
    }
    pass_progress.Finish();
  };
  if (whole_run) {
    unscored_pass("eval (incision pass)", &schedules, nullptr);
    for (auto& [camera, schedule] : schedules) {
      schedule.Finish();
      incisions.try_emplace(camera, schedule.causal());  // what the summary reports: the pass's last estimate
    }
  }
  // Offline depth smoothing (EvalOptions::depth_smoothing): the poses of a
  // pass like the measured one, smoothed per scope in frame order (the
  // samples' segments keep sequences apart); the measured pass then moves
  // each pose along its ray to the smoothed distance.
  const bool smoothing = eval.depth_smoothing.half_window_s > 0;
  std::vector<DepthSample> raw_samples;
  std::vector<Eigen::Vector3d> smoothed_tips;
  int frames_smoothed = 0;
  if (smoothing) {
    raw_samples.resize(rows.size());
    unscored_pass("eval (pose pass)", nullptr, &raw_samples);
    smoothed_tips.resize(rows.size());
    std::map<int, std::vector<size_t>> runs;  // scope -> its rows, in order
    for (size_t i = 0; i < rows.size(); ++i) runs[rows[i]->camera].push_back(i);
    for (const auto& [key, members] : runs) {
      std::vector<DepthSample> seq;
      for (size_t i : members) seq.push_back(raw_samples[i]);
      const std::vector<Eigen::Vector3d> out = SmoothDepths(seq, eval.depth_smoothing);
      for (size_t k = 0; k < members.size(); ++k) smoothed_tips[members[k]] = out[k];
    }
  }
  reset_detectors();
  Progress progress("eval", static_cast<int64_t>(rows.size()), show_progress);
  for (size_t i = 0; i < rows.size(); ++i) {
    const GroundTruthRow& gt = *rows[i];
    const cv::Mat bgr_in = read_frame(gt), bgr = work_of(gt).Frame(bgr_in);
    const auto td0 = Clock::now();
    std::vector<cv::Point2d> pts;
    std::vector<int> idx;
    PixelDetection det;
    detect(gt, bgr_in, &det, &pts, &idx);
    several_instruments += detector && det.NumInstruments() > 1;
    const double det_ms = Ms(td0, Clock::now());
    const ShaftMaskView mask = mask_for(gt, det);
    GeometryWork work;
    // Causal, as the tracker runs it: each frame's prior comes from the
    // poses of this scope's earlier frames only (or, with whole_run, from
    // the first pass's estimate over all of them).
    if (pipe.incision.prior_sigma_deg > 0) incision_truth[gt.camera] = gt.incision_in_cam_mm;
    IncisionEstimator* incision = nullptr;
    const IncisionEstimator* prior = prior_for(i, &incisions, &incision);
    RunGeometryInto(bgr, pts, work_of(gt).camera(), pipe, idx, spacing_mm, mask, prior, edge_refiner_of(gt), &work);
    frames_small_frame_refiner += pipe.edge_refiner.UsesSmallFrameModel(work_of(gt).scale_x());
    GeometryResult& r = work.result;
    if (smoothing && r.ok && raw_samples[i].measured) {
      // The same pose as the pose pass's (same frame, same prior): scaled
      // along its ray by the smoothed distance's ratio to that pass's.
      const double raw = raw_samples[i].tip_in_cam_mm.norm();
      if (raw > 0 && smoothed_tips[i] != raw_samples[i].tip_in_cam_mm) {
        r.pose.tip_in_cam_mm *= smoothed_tips[i].norm() / raw;
        ++frames_smoothed;
      }
    }
    if (incision && r.pose_without_prior.ok)
      incision->Add(r.pose_without_prior.tip_in_cam_mm, r.pose_without_prior.axis_in_cam);
    frames_with_prior += r.ok && r.incision_prior_used;
    if (r.edges.ok || r.edge_refinement.implausible) {
      sides_searched += 2;
      sides_refined += r.edge_refinement.moved[0] + r.edge_refinement.moved[1];
      refinements_refused += r.edge_refinement.implausible;
    }
    poses_reflected += r.ok && r.points_reflected;
    poses_width_floor_lowered += r.ok && r.width_floor_lowered;
    poses_faint_edges += r.ok && r.faint_edges;
    poses_pair_by_incision += r.ok && r.pair_chosen_by_incision;
    poses_withheld_by_incision += r.rejected_by_incision;
    if (r.tip.ok) {
      ++junctions;
      junctions_rim_fitted += r.tip.rim_fitted;
    }
    if (eval.debug_error_mm > 0 && debug_written < eval.debug_max_frames && gt.NumPointsPresent() >= 2 &&
        (!r.ok || (r.pose.tip_in_cam_mm - gt.tip_in_cam_mm).norm() > eval.debug_error_mm)) {
      const fs::path dir = fs::path(out_dir) / "debug";
      fs::create_directories(dir, ec);
      const std::string name = std::to_string(gt.frame) + "_" + std::to_string(gt.camera) + ".jpg";
      if (!cv::imwrite((dir / name).string(), DebugPicture(bgr, gt, pts, work)))
        throw InputError("cannot write '" + (dir / name).string() + "'");
      ++debug_written;
    }
    const bool full = gt.NumPointsPresent() == 5 && gt.edges_valid;
    fully_visible += full;
    csv << gt.frame << ',' << gt.camera << ',' << gt.background << ',' << gt.path << ',' << int(full) << ','
        << (r.ok ? "ok" : "no_pose") << ',' << r.failed_stage << ',' << '"' << r.reason << '"' << ',' << gt.tip_in_cam_mm.x()
        << ',' << gt.tip_in_cam_mm.y() << ',' << gt.tip_in_cam_mm.z();
    if (r.ok) {
      ++with_pose;
      fully_visible_with_pose += full;
      const Eigen::Vector3d d = (r.pose.tip_in_cam_mm - gt.tip_in_cam_mm).cwiseAbs();
      const double o = std::acos(std::clamp(r.pose.axis_in_cam.dot(gt.axis_in_cam), -1.0, 1.0)) * 180 / M_PI;
      ex.push_back(d.x());
      ey.push_back(d.y());
      ez.push_back(d.z());
      ee.push_back(d.norm());
      eo.push_back(o);
      csv << ',' << r.pose.tip_in_cam_mm.x() << ',' << r.pose.tip_in_cam_mm.y() << ',' << r.pose.tip_in_cam_mm.z() << ','
          << d.x() << ',' << d.y() << ',' << d.z() << ',' << d.norm() << ',' << o << ',' << r.point_residual_px;
    } else {
      ++failures[r.failed_stage];
      csv << ",,,,,,,,," << r.point_residual_px;
    }
    csv << ',' << det_ms << ',' << r.contour_ms << ',' << r.edges_ms << ',' << r.tip_ms << ',' << r.pose_ms << ','
        << det.NumPresent();
    for (int k = 0; k < 5; ++k) {
      csv << ',';
      if (gt.points[k].present && det.points[k].present) {
        const double e = std::hypot(det.points[k].px.x - gt.points[k].u_px, det.points[k].px.y - gt.points[k].v_px);
        point_err[k].push_back(e);
        csv << e;
      }
    }
    // Where a pose error comes from: each found edge line's mean signed
    // distance from the true one at the segment's two ends (positive: outside
    // the true shaft, i.e. too wide), their mean angle to the true lines, and
    // the tip's error along the true axis (+ toward the handle: the tip
    // module's share of the error).
    csv << ',';
    if (r.edges.ok && gt.edges_valid) csv << SignedEdgeError(r.edges.left, gt.edge_left, gt.edge_right);
    csv << ',';
    if (r.edges.ok && gt.edges_valid) csv << SignedEdgeError(r.edges.right, gt.edge_right, gt.edge_left);
    csv << ',';
    if (r.edges.ok && gt.edges_valid)
      csv << 0.5 * (EdgeAngleErrorDeg(r.edges.left, gt.edge_left) + EdgeAngleErrorDeg(r.edges.right, gt.edge_right));
    csv << ',';
    if (r.ok) csv << (r.pose.tip_in_cam_mm - gt.tip_in_cam_mm).dot(gt.axis_in_cam);
    csv << ',' << gt.axis_in_cam.x() << ',' << gt.axis_in_cam.y() << ',' << gt.axis_in_cam.z();
    if (r.ok) csv << ',' << r.pose.axis_in_cam.x() << ',' << r.pose.axis_in_cam.y() << ',' << r.pose.axis_in_cam.z();
    else csv << ",,,";
    csv << ',' << int(r.ok && r.incision_prior_used) << ',';
    // All five points as the pose places them (the axis points k·spacing
    // from the estimated tip, projected): the Table 2 layout for the whole
    // pipeline, where point_error_px is the detector's alone. Point 1 is the
    // tip_reprojection_px column (compare p1_err_px, the detector's own).
    // Points 2-5 go in the last columns, with point 5's error along the
    // true shaft (+ toward the handle): a depth error moves the far points
    // along the shaft, an axis error across it.
    std::array<std::optional<double>, 5> pose_err_px;
    std::optional<double> p5_along_px;
    if (r.ok) {
      for (int k = 0; k < 5; ++k) {
        const Eigen::Vector3d P = r.pose.tip_in_cam_mm + (k * data.point_spacing_mm()) * r.pose.axis_in_cam;
        if (!gt.points[k].present || P.z() <= 1) continue;
        const cv::Point2d q = work_of(gt).camera().Project(P);
        pose_err_px[k] = std::hypot(q.x - gt.points[k].u_px, q.y - gt.points[k].v_px);
        pose_point_px[k].push_back(*pose_err_px[k]);
        if (k == 4 && gt.points[0].present) {
          const cv::Point2d along(gt.points[4].u_px - gt.points[0].u_px, gt.points[4].v_px - gt.points[0].v_px);
          const double len = cv::norm(along);
          if (len > 0) p5_along_px = ((q.x - gt.points[4].u_px) * along.x + (q.y - gt.points[4].v_px) * along.y) / len;
        }
      }
      if (pose_err_px[0]) csv << *pose_err_px[0];
    }
    // The pair's width error at its two ends, in the undistorted image where
    // the true edges are straight: their difference is what tilts the axis
    // toward or away from the camera (orientation's largest part).
    csv << ',';
    if (r.edges.ok && gt.edges_valid) {
      const auto ends = PairWidthErrorAtEnds(work_of(gt).camera(), r.edges.left, r.edges.right, gt.edge_left, gt.edge_right);
      csv << ends.first << ',' << ends.second << ',' << cv::norm(r.edges.left.base_px - r.edges.left.tip_px);
    } else {
      csv << ",,";
    }
    csv << ',';
    if (work.mask_width_px > 0) csv << work.mask_width_px;
    csv << ',';
    if (r.edges.ok) csv << EdgeDetector::PairWidthPx(r.edges.left, r.edges.right, work.points);
    csv << ',';
    if (r.pair_incision_cost >= 0 && r.pair_incision_cost < 1e17) csv << r.pair_incision_cost;
    csv << ',';
    if (r.pair_incision_angle_deg >= 0 && r.pair_incision_angle_deg < 1e8) csv << r.pair_incision_angle_deg;
    csv << ',';
    if (r.pose_incision_cost >= 0 && r.pose_incision_cost < 1e17) csv << r.pose_incision_cost;
    for (int k = 1; k < 5; ++k) {
      csv << ',';
      if (pose_err_px[k]) csv << *pose_err_px[k];
    }
    csv << ',';
    if (p5_along_px) csv << *p5_along_px;
    csv << '\n';
    const int gt_points = gt.NumPointsPresent();
    if (gt_points >= 2) {
      ++frames_with_tool;
      const bool found = det.NumPresent() >= 2;
      frames_detected += found;
      auto& cell = detected_by_layout[gt.background + "/" + gt.path];
      cell.first += found;
      ++cell.second;
    } else if (gt_points == 0 && !gt.visible) {
      ++frames_tool_free;
      false_positives += det.NumPresent() > 0;
    }
    if (gt.camera == traj_cam && gt.sequence == traj_seq) {
      traj_t.push_back(gt.time_s);
      for (int k = 0; k < 3; ++k) {
        traj_gt[k].push_back(gt.tip_in_cam_mm[k]);
        traj_est[k].push_back(r.ok ? r.pose.tip_in_cam_mm[k] : std::nan(""));
      }
    }
    t_det.push_back(det_ms);
    if (pts.size() >= 2) t_con.push_back(r.contour_ms);
    if (r.edges_ms > 0) t_edg.push_back(r.edges_ms);
    if (r.tip_ms > 0) t_tip.push_back(r.tip_ms);
    if (r.pose_ms > 0) t_pose.push_back(r.pose_ms);
    progress.Update(static_cast<int64_t>(i + 1));
  }
  progress.Finish();
  Json s;
  s["dataset"] = data.dir();
  s["detector"] = detector ? detector_description : std::string("oracle");
  if (detector) {
    // The measured pass's (each pass starts its detectors afresh).
    int rechecked = 0;
    for (const auto& [camera, d] : scope_detectors) rechecked += d->rechecked_frames();
    s["detector_rechecked_frames"] = rechecked;
  }
  if (pipe.edge_refiner.model != "none") {
    // The path as EdgeRefiner resolves it, whether or not a scope used it.
    s["edge_refiner"] = {{"model", ResolveModelPath(pipe.edge_refiner.model, "lapose-edge-refiner.onnx")},
                         {"small_frame_model", pipe.edge_refiner.SmallFrameModelPath()},
                         {"small_frame_min_upscale", pipe.edge_refiner.small_frame_min_upscale},
                         {"frames_small_frame_model", frames_small_frame_refiner},
                         {"undistorted_fit", pipe.edge_refiner.undistorted_fit},
                         {"passes", pipe.edge_refiner.passes},
                         {"repeat_move_px", pipe.edge_refiner.repeat_move_px},
                         {"sides_moved", sides_refined},
                         {"pairs_refused_implausible", refinements_refused},
                         {"sides_of_pairs", sides_searched}};
  } else {
    s["edge_refiner"] = "none";
  }
  s["tip"] = {{"rim_fit", pipe.tip.rim_fit}, {"junctions", junctions}, {"rim_fitted", junctions_rim_fitted}};
  s["reflect_retry"] = {{"enabled", pipe.reflect_retry}, {"poses", poses_reflected}};
  s["width_floor_lowered"] = {{"fraction_of_mask", pipe.width_floor_mask_fallback},
                              {"poses", poses_width_floor_lowered}};
  s["faint_edges"] = {{"min_score", pipe.faint_edges_min_score}, {"poses", poses_faint_edges}};
  s["pair_by_incision"] = {{"recheck_cost", pipe.incision_pair_recheck_cost},
                           {"cost_ratio", pipe.incision_pair_cost_ratio},
                           {"poses", poses_pair_by_incision},
                           {"max_pose_cost", pipe.max_pose_incision_cost},
                           {"poses_withheld", poses_withheld_by_incision}};
  s["oracle_noise_px"] = eval.oracle_noise_px;
  {
    Json wr = Json::array();
    for (const WorkingResolution& w : works)
      wr.push_back({{"input", {w.input_size().width, w.input_size().height}},
                    {"working", {w.working_size().width, w.working_size().height}}});
    s["working_resolution"] = wr;  // per scope; pixel errors are in working pixels
  }
  s["oracle_dropout"] = eval.oracle_dropout;
  s["frames"] = rows.size();
  s["frames_with_pose"] = with_pose;
  s["detection_rate"] = static_cast<double>(with_pose) / rows.size();
  s["frames_fully_visible"] = fully_visible;
  s["pose_rate_fully_visible"] = fully_visible ? static_cast<double>(fully_visible_with_pose) / fully_visible : 0.0;
  s["failures_by_stage"] = failures;
  {
    Json pe;
    std::vector<double> all;
    for (int k = 0; k < 5; ++k) {
      pe["p" + std::to_string(k + 1)] = Stats(point_err[k]);
      all.insert(all.end(), point_err[k].begin(), point_err[k].end());
    }
    pe["all"] = Stats(all);
    s["point_error_px"] = pe;
    s["frames_with_tool"] = frames_with_tool;
    s["point_detection_rate"] = frames_with_tool ? static_cast<double>(frames_detected) / frames_with_tool : 0.0;
    Json layout;
    for (const auto& [key, cell] : detected_by_layout)
      layout[key] = {{"detected", cell.first}, {"frames", cell.second},
                     {"rate", static_cast<double>(cell.first) / cell.second}};
    s["point_detection_by_background_path"] = layout;
    s["frames_tool_free"] = frames_tool_free;
    s["false_positive_rate"] = frames_tool_free ? static_cast<double>(false_positives) / frames_tool_free : 0.0;
    // The generator renders one instrument: any frame reported with more is
    // a false second instrument.
    s["frames_with_several_instruments"] = several_instruments;
  }
  if (pipe.incision.prior_sigma_deg > 0) {
    // The learned incision per scope against the generator's (datasets from
    // `lapose annotate` have none: true_in_cam_mm is then zero).
    Json scopes = Json::array();
    for (const auto& [camera, est] : incisions) {
      Json c = {{"camera", camera}, {"observations", est.observations()}, {"resets", est.resets()},
                {"disagreements_ignored", est.disagreements_ignored()},
                {"has_estimate", est.has_estimate()}};
      if (whole_run) c["stretches"] = schedules.at(camera).stretches();
      if (est.has_estimate()) {
        const Eigen::Vector3d& e = est.incision_in_cam_mm();
        const Eigen::Vector3d& t = incision_truth[camera];
        c["estimated_in_cam_mm"] = {e.x(), e.y(), e.z()};
        c["true_in_cam_mm"] = {t.x(), t.y(), t.z()};
        c["error_mm"] = (e - t).norm();
        c["axis_residual_deg_median"] = est.residual_deg();
      }
      scopes.push_back(c);
    }
    s["incision"] = {{"prior_sigma_deg", pipe.incision.prior_sigma_deg},
                     {"whole_run", whole_run},
                     {"frames_with_prior", frames_with_prior},
                     {"scopes", scopes}};
  }
  if (smoothing)
    s["depth_smoothing"] = {{"half_window_s", eval.depth_smoothing.half_window_s},
                            {"max_step_mm", eval.depth_smoothing.max_step_mm},
                            {"frames_smoothed", frames_smoothed}};
  s["error_mm"] = {{"x", Stats(ex)}, {"y", Stats(ey)}, {"z", Stats(ez)}, {"euclid", Stats(ee)}};
  s["orientation_error_deg"] = Stats(eo);
  s["tip_reprojection_px"] = Stats(pose_point_px[0]);
  Json pose_points;
  std::vector<double> pose_points_all;  // the five pooled, as the detector's "all" (the mean point error)
  for (int k = 0; k < 5; ++k) {
    pose_points["p" + std::to_string(k + 1)] = Stats(pose_point_px[k]);
    pose_points_all.insert(pose_points_all.end(), pose_point_px[k].begin(), pose_point_px[k].end());
  }
  pose_points["all"] = Stats(pose_points_all);
  s["pose_point_error_px"] = pose_points;
  s["stage_ms"] = {{"detect", Stats(t_det)}, {"contour", Stats(t_con)}, {"edges", Stats(t_edg)}, {"tip", Stats(t_tip)},
                   {"pose", Stats(t_pose)}};
  s["pipeline"] = {{"contour", ContourVariantName(pipe.contour.variant)},
                   {"edges_impl", pipe.edges.impl == EdgeSearchImpl::kFast ? "fast" : pipe.edges.impl == EdgeSearchImpl::kMap ? "map" : "literal"},
                   {"theta_rotate_deg", pipe.edges.theta_rotate_deg},
                   {"theta_rotate_step_deg", pipe.edges.theta_rotate_step_deg},
                   {"lambda_shift_px", pipe.edges.lambda_shift_px},
                   {"lambda_shift_step_px", pipe.edges.lambda_shift_step_px},
                   {"subpixel_refine", pipe.edges.subpixel_refine},
                   {"use_point_spacing", pipe.use_point_spacing},
                   {"shaft_radius_mm", pipe.pose.shaft_radius_mm}};
  {
    std::vector<cv::Mat> panels;
    const char* axis_names[] = {"x", "y", "z"};
    for (int k = 0; k < 3; ++k) {
      panels.push_back(LinePlot(std::string("tip ") + axis_names[k] + " (camera frame), sequence " +
                                    std::to_string(traj_seq) + ", scope " + std::to_string(traj_cam),
                                "time (s)", "mm",
                                {{"ground truth", traj_t, traj_gt[k], PlotColour(0)},
                                 {"estimate", traj_t, traj_est[k], PlotColour(3)}},
                                cv::Size(1000, 300)));
    }
    cv::Mat stacked;
    cv::vconcat(panels, stacked);
    cv::imwrite((fs::path(out_dir) / "trajectory.png").string(), stacked);
  }
  WriteFileAtomically((fs::path(out_dir) / "per_frame.csv").string(), csv.str());
  WriteFileAtomically((fs::path(out_dir) / "summary.json").string(), s.dump(2) + "\n");
  return s;
}

std::string FormatSummary(const Json& s) {
  std::ostringstream os;
  char buf[256];
  auto num = [](const Json& j) { return j.is_null() ? std::nan("") : j.get<double>(); };
  std::snprintf(buf, sizeof(buf), "frames %d, with pose %d (%.1f %%), fully visible %d (pose on %.1f %% of them)\n",
                s["frames"].get<int>(), s["frames_with_pose"].get<int>(), 100 * s["detection_rate"].get<double>(),
                s["frames_fully_visible"].get<int>(), 100 * s["pose_rate_fully_visible"].get<double>());
  os << buf;
  if (s.contains("edge_refiner") && s["edge_refiner"].is_object()) {
    const Json& er = s["edge_refiner"];
    // The model the frames saw: the small-frame one when their scope is
    // upscaled enough (older summaries have no such key).
    const int small_frames = er.value("frames_small_frame_model", 0);
    std::string model = er["model"].get<std::string>();
    if (small_frames == s["frames"].get<int>()) {
      std::snprintf(buf, sizeof(buf), " (frames upscaled %.2fx or more)", er["small_frame_min_upscale"].get<double>());
      model = er["small_frame_model"].get<std::string>() + buf;
    } else if (small_frames > 0) {
      model += ", on " + std::to_string(small_frames) + " upscaled frames " + er["small_frame_model"].get<std::string>();
    }
    os << "edge refiner: " << model << ", moved " << er["sides_moved"].get<int>() << " of "
       << er["sides_of_pairs"].get<int>() << " sides (" << er.value("pairs_refused_implausible", 0)
       << " pairs refused: left implausible)\n";
  }
  if (s.contains("reflect_retry") && s["reflect_retry"]["poses"].get<int>() > 0) {
    std::snprintf(buf, sizeof(buf), "reflect retry: %d poses from points 2-5 folded through point 1\n",
                  s["reflect_retry"]["poses"].get<int>());
    os << buf;
  }
  if (s.contains("width_floor_lowered") && s["width_floor_lowered"]["poses"].get<int>() > 0) {
    std::snprintf(buf, sizeof(buf),
                  "width floor lowered: %d poses from a pair narrower than the width floor asked for "
                  "(at least %.2f of the mask's width)\n",
                  s["width_floor_lowered"]["poses"].get<int>(),
                  s["width_floor_lowered"]["fraction_of_mask"].get<double>());
    os << buf;
  }
  if (s.contains("faint_edges") && s["faint_edges"]["poses"].get<int>() > 0) {
    std::snprintf(buf, sizeof(buf),
                  "faint edges: %d poses from sides scoring under the search's minimum (at least %.3f)\n",
                  s["faint_edges"]["poses"].get<int>(), s["faint_edges"]["min_score"].get<double>());
    os << buf;
  }
  if (s.contains("pair_by_incision") && s["pair_by_incision"]["poses"].get<int>() > 0) {
    std::snprintf(buf, sizeof(buf),
                  "pair by incision: %d poses from a runner-up pair (the chosen one fitted the incision at a cost "
                  "over %.0f)\n",
                  s["pair_by_incision"]["poses"].get<int>(), s["pair_by_incision"]["recheck_cost"].get<double>());
    os << buf;
  }
  if (s.contains("pair_by_incision") && s["pair_by_incision"].value("poses_withheld", 0) > 0) {
    std::snprintf(buf, sizeof(buf),
                  "withheld by incision: %d poses whose pair still fitted the incision at a cost over %.0f\n",
                  s["pair_by_incision"]["poses_withheld"].get<int>(), s["pair_by_incision"]["max_pose_cost"].get<double>());
    os << buf;
  }
  if (s.contains("tip") && s["tip"]["rim_fit"].get<bool>()) {
    std::snprintf(buf, sizeof(buf), "tip rim fit: %d of %d junctions\n", s["tip"]["rim_fitted"].get<int>(),
                  s["tip"]["junctions"].get<int>());
    os << buf;
  }
  if (s.contains("point_error_px")) {
    const Json& pe = s["point_error_px"];
    // The detector's description is longer than buf (it was cut off there,
    // and the detection rate with it).
    os << "detector: " << s["detector"].get<std::string>();
    if (s.value("detector_rechecked_frames", 0) > 0)
      os << "; " << s["detector_rechecked_frames"].get<int>() << " frames rechecked with the up-down view";
    os << "\n";
    std::snprintf(buf, sizeof(buf), "points: detection (>= 2 of 5) %.1f %% of %d frames with a tool",
                  100 * s["point_detection_rate"].get<double>(), s["frames_with_tool"].get<int>());
    os << buf;
    if (s["frames_tool_free"].get<int>() > 0) {
      std::snprintf(buf, sizeof(buf), ", false positives %.1f %% of %d tool-free frames",
                    100 * s["false_positive_rate"].get<double>(), s["frames_tool_free"].get<int>());
      os << buf;
    }
    os << "\npixel error (px)  p1      p2      p3      p4      p5      all\n  mean         ";
    for (const char* k : {"p1", "p2", "p3", "p4", "p5", "all"}) {
      std::snprintf(buf, sizeof(buf), " %7.2f", num(pe[k]["mean"]));
      os << buf;
    }
    os << "\n  median       ";
    for (const char* k : {"p1", "p2", "p3", "p4", "p5", "all"}) {
      std::snprintf(buf, sizeof(buf), " %7.2f", num(pe[k]["median"]));
      os << buf;
    }
    os << "\n";
  }
  os << "                 mean      std      p95\n";
  for (const char* k : {"x", "y", "z", "euclid"}) {
    const Json& e = s["error_mm"][k];
    std::snprintf(buf, sizeof(buf), "error %-6s mm %8.3f %8.3f %8.3f\n", k, num(e["mean"]), num(e["std"]), num(e["p95"]));
    os << buf;
  }
  const Json& o = s["orientation_error_deg"];
  std::snprintf(buf, sizeof(buf), "orientation deg %8.3f %8.3f %8.3f\n", num(o["mean"]), num(o["std"]), num(o["p95"]));
  os << buf;
  if (s.contains("tip_reprojection_px")) {
    const Json& t = s["tip_reprojection_px"];
    std::snprintf(buf, sizeof(buf), "tip in image px %8.3f %8.3f %8.3f   (the estimated tip projected, to the true point 1)\n",
                  num(t["mean"]), num(t["std"]), num(t["p95"]));
  } else {
    buf[0] = 0;
  }
  os << buf;
  if (s.contains("pose_point_error_px") && s["pose_point_error_px"]["p1"].contains("mean")) {
    os << "points from pose px";
    for (int k = 1; k <= 5; ++k) {
      const Json& e = s["pose_point_error_px"]["p" + std::to_string(k)];
      std::snprintf(buf, sizeof(buf), " p%d %.2f", k, e.contains("mean") ? num(e["mean"]) : -1.0);
      os << buf;
    }
    const Json& all = s["pose_point_error_px"]["all"];
    std::snprintf(buf, sizeof(buf), " all %.2f", all.contains("mean") ? num(all["mean"]) : -1.0);
    os << buf << "   (mean; the five axis points of the pose, projected)\n";
  }
  if (s.contains("incision")) {
    const Json& in = s["incision"];
    std::snprintf(buf, sizeof(buf), "incision prior (sigma %.2f deg) on %d frames", in["prior_sigma_deg"].get<double>(),
                  in["frames_with_prior"].get<int>());
    os << buf;
    for (const Json& c : in["scopes"])
      if (c.contains("error_mm")) {
        std::snprintf(buf, sizeof(buf), "; scope %d: %.1f mm from the true incision", c["camera"].get<int>(),
                      c["error_mm"].get<double>());
        os << buf;
      }
    os << "\n";
  }
  os << "stage ms         median    mean      p95\n";
  for (const char* k : {"detect", "contour", "edges", "tip", "pose"}) {
    const Json& t = s["stage_ms"][k];
    std::snprintf(buf, sizeof(buf), "  %-13s %8.3f %8.3f %8.3f\n", k, num(t["median"]), num(t["mean"]), num(t["p95"]));
    os << buf;
  }
  return os.str();
}

Json Sweep(const Dataset& data, const EvalOptions& eval, const GeometryPipelineOptions& base, const std::string& out_dir,
           bool show_progress) {
  std::ostringstream md, csv;
  md << "| contour | λ_shift-step (px) | θ_rotate-step (°) | X (mm) | Y (mm) | Z (mm) | orient. (°) | pose rate | "
        "contour ms | Alg. 1 ms |\n|---|---|---|---|---|---|---|---|---|---|\n";
  csv << "contour,lambda_shift_step_px,theta_rotate_step_deg,x_mm_mean,x_mm_std,y_mm_mean,y_mm_std,z_mm_mean,z_mm_std,"
         "orientation_deg_mean,orientation_deg_std,pose_rate,contour_ms_median,edges_ms_median\n";
  Json all = Json::array();
  // Curves against θ_rotate-step, one per (variant, λ_shift-step), as the paper's Figs. 7-9.
  std::vector<PlotSeries> pos, ori, tim;
  const bool masks = !data.rows().empty() && !data.rows().front().mask.empty();
  std::vector<ContourVariant> variants = {ContourVariant::kCannyPaper, ContourVariant::kCannyFast,
                                         ContourVariant::kCannyChroma};
  if (masks) variants.push_back(ContourVariant::kMask);  // our stand-in for the paper's segmentation variant
  for (ContourVariant cv : variants) {
    for (double ls : {1.0, 2.0, 3.0}) {
      const std::string name = std::string(ContourVariantName(cv)) + ", shift step " + std::to_string(static_cast<int>(ls));
      const cv::Scalar colour = PlotColour(static_cast<int>(pos.size()));
      pos.push_back({name, {}, {}, colour});
      ori.push_back({name, {}, {}, colour});
      tim.push_back({name, {}, {}, colour});
      for (double ts : {0.1, 0.5, 1.0}) {
        GeometryPipelineOptions p = base;
        p.contour.variant = cv;
        p.ApplyContourDefaults();
        p.edges.lambda_shift_step_px = ls;
        p.edges.theta_rotate_step_deg = ts;
        char sub[96];
        std::snprintf(sub, sizeof(sub), "%s_l%.0f_t%.1f", ContourVariantName(cv), ls, ts);
        const Json s = Evaluate(data, eval, p, (fs::path(out_dir) / sub).string(), show_progress);
        const Json& e = s["error_mm"];
        auto v = [](const Json& j) { return j.is_null() ? std::nan("") : j.get<double>(); };
        char line[512];
        std::snprintf(line, sizeof(line), "| %s | %.0f | %.1f | %.3f ± %.3f | %.3f ± %.3f | %.3f ± %.3f | %.3f ± %.3f | %.1f %% | %.1f | %.2f |\n",
                      ContourVariantName(cv), ls, ts, v(e["x"]["mean"]), v(e["x"]["std"]), v(e["y"]["mean"]), v(e["y"]["std"]),
                      v(e["z"]["mean"]), v(e["z"]["std"]), v(s["orientation_error_deg"]["mean"]),
                      v(s["orientation_error_deg"]["std"]), 100 * v(s["detection_rate"]),
                      v(s["stage_ms"]["contour"]["median"]), v(s["stage_ms"]["edges"]["median"]));
        md << line;
        std::snprintf(line, sizeof(line), "%s,%.0f,%.1f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.3f,%.3f\n",
                      ContourVariantName(cv), ls, ts, v(e["x"]["mean"]), v(e["x"]["std"]), v(e["y"]["mean"]),
                      v(e["y"]["std"]), v(e["z"]["mean"]), v(e["z"]["std"]), v(s["orientation_error_deg"]["mean"]),
                      v(s["orientation_error_deg"]["std"]), v(s["detection_rate"]), v(s["stage_ms"]["contour"]["median"]),
                      v(s["stage_ms"]["edges"]["median"]));
        csv << line;
        all.push_back(s);
        for (auto* series : {&pos.back(), &ori.back(), &tim.back()}) series->x.push_back(ts);
        pos.back().y.push_back(v(e["euclid"]["mean"]));
        ori.back().y.push_back(v(s["orientation_error_deg"]["mean"]));
        tim.back().y.push_back(v(s["stage_ms"]["edges"]["median"]));
      }
    }
  }
  cv::imwrite((fs::path(out_dir) / "sweep_position.png").string(),
              LinePlot("Tip position error (Euclidean, mean)", "theta_rotate-step (deg)", "mm", pos));
  cv::imwrite((fs::path(out_dir) / "sweep_orientation.png").string(),
              LinePlot("Orientation error (mean)", "theta_rotate-step (deg)", "deg", ori));
  cv::imwrite((fs::path(out_dir) / "sweep_time.png").string(),
              LinePlot("Algorithm 1 time (median)", "theta_rotate-step (deg)", "ms", tim));
  WriteFileAtomically((fs::path(out_dir) / "sweep.md").string(), md.str());
  WriteFileAtomically((fs::path(out_dir) / "sweep.csv").string(), csv.str());
  return all;
}

}  // namespace lapose
