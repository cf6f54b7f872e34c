#include "lapose/eval/evaluation.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <opencv2/imgproc.hpp>

#include "lapose/synth/generator.h"
#include "lapose/synth/test_scene.h"
#include "lapose/util/error.h"
#include "lapose/util/random.h"

namespace lapose {
namespace {

TEST(Geometry, CleanFramesGiveAccurateTipAndAxis) {
  CameraModel cam;
  const auto frames = CleanTestFrames(6, 4, &cam);
  ASSERT_GE(frames.size(), 4u);
  GeometryPipelineOptions o;
  double max_mm = 0, max_deg = 0, max_junction_px = 0;
  for (const TestFrame& f : frames) {
    std::vector<cv::Point2d> pts;
    for (const auto& p : f.gt.points) pts.emplace_back(p.u_px, p.v_px);
    const GeometryResult r = RunGeometry(f.bgr, pts, cam, o);
    ASSERT_TRUE(r.ok) << r.failed_stage << ": " << r.reason;
    const cv::Point2d rim = cam.Project(NearRimPoint(f.pose, 2.5));
    max_junction_px = std::max(max_junction_px, cv::norm(r.tip.junction_px - rim));
    max_mm = std::max(max_mm, (r.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm());
    max_deg = std::max(max_deg, std::acos(std::clamp(r.pose.axis_in_cam.dot(f.gt.axis_in_cam), -1.0, 1.0)) * 180 / M_PI);
  }
  RecordProperty("max_tip_error_mm", std::to_string(max_mm));
  RecordProperty("max_axis_error_deg", std::to_string(max_deg));
  RecordProperty("max_junction_error_px", std::to_string(max_junction_px));
  EXPECT_LT(max_junction_px, 1.5);  // the tip module finds the near rim
  EXPECT_LT(max_mm, 3.0);
  EXPECT_LT(max_deg, 1.5);
}

// The detector's direction wrong: points 2-5 beyond point 1 on the head's
// side, all of them (reversed) or all but point 2 (straddling, as on the
// long heads of the in-vivo frames), after a tip stage that found no
// junction (in vivo the pair then ran along the head). The retry folds the
// points back and finds the pose; after a failed edge stage it does not run.
TEST(Geometry, ReflectRetryFoldsPointsFromTheHeadsSideBack) {
  CameraModel cam;
  const auto frames = CleanTestFrames(6, 4, &cam);
  ASSERT_GE(frames.size(), 4u);
  int tried = 0;
  for (const TestFrame& f : frames) {
    for (const int first_reflected : {1, 2}) {
      std::vector<cv::Point2d> truth, pts;
      for (const auto& p : f.gt.points) truth.emplace_back(p.u_px, p.v_px);
      pts = truth;
      bool inside = pts.size() == 5;
      for (size_t k = first_reflected; k < pts.size(); ++k) {
        pts[k] = 2.0 * pts[0] - pts[k];
        inside = inside && pts[k].x >= 0 && pts[k].y >= 0 && pts[k].x < cam.width() && pts[k].y < cam.height();
      }
      if (!inside) continue;
      ++tried;
      GeometryPipelineOptions o;
      auto failed_at = [&](const char* stage) {
        GeometryWork w;
        w.points = pts;
        w.result.failed_stage = stage;
        w.result.reason = "as the stage said";
        w.result.tip_ms = 1.0;
        return w;
      };
      GeometryWork edges_failed = failed_at("edges");
      EXPECT_FALSE(GeometryReflectRetry(f.bgr, ShaftMaskView(), cam, o, nullptr, &edges_failed));
      EXPECT_EQ(edges_failed.points, pts);
      GeometryWork tip_failed = failed_at("tip");
      o.reflect_retry = false;
      EXPECT_FALSE(GeometryReflectRetry(f.bgr, ShaftMaskView(), cam, o, nullptr, &tip_failed));
      o.reflect_retry = true;
      ASSERT_TRUE(GeometryReflectRetry(f.bgr, ShaftMaskView(), cam, o, nullptr, &tip_failed))
          << "reflected from point " << first_reflected + 1 << ": " << tip_failed.result.failed_stage << ": "
          << tip_failed.result.reason;
      const GeometryResult& r = tip_failed.result;
      ASSERT_TRUE(r.ok);
      EXPECT_TRUE(r.points_reflected);
      EXPECT_GE(r.tip_ms, 1.0);  // the failed run's time is kept
      ASSERT_EQ(tip_failed.points.size(), truth.size());
      for (size_t k = 0; k < truth.size(); ++k) EXPECT_LT(cv::norm(tip_failed.points[k] - truth[k]), 1e-9) << k;
      EXPECT_LT((r.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm(), 3.0);
      EXPECT_LT(std::acos(std::clamp(r.pose.axis_in_cam.dot(f.gt.axis_in_cam), -1.0, 1.0)) * 180 / M_PI, 1.5);
    }
  }
  EXPECT_GE(tried, 4);
}

TEST(Geometry, PointReprojectionResidualFlagsInconsistentPoses) {
  CameraModel cam;
  const auto frames = CleanTestFrames(4, 4, &cam);
  ASSERT_GE(frames.size(), 2u);
  GeometryPipelineOptions o;
  o.max_point_residual_px = 5;
  for (const TestFrame& f : frames) {
    std::vector<cv::Point2d> pts;
    for (const auto& p : f.gt.points) pts.emplace_back(p.u_px, p.v_px);
    const std::vector<int> idx = {0, 1, 2, 3, 4};
    // The right spacing: the pose explains the points to a pixel or two.
    const GeometryResult good = RunGeometry(f.bgr, pts, cam, o, idx, 10.0);
    ASSERT_TRUE(good.ok) << good.reason;
    EXPECT_LT(good.point_residual_px, 2.0);
    // Claiming twice the spacing: no edge pair can explain the points; refused.
    const GeometryResult bad = RunGeometry(f.bgr, pts, cam, o, idx, 20.0);
    EXPECT_FALSE(bad.ok);
    EXPECT_GT(bad.point_residual_px, 5.0);
    EXPECT_NE(bad.reason.find("inconsistent"), std::string::npos);
  }
}

// The frame with the surround beyond the shaft's left edge painted in the
// shaft's own colour near that edge, in a band `tip_band_px` wide at the
// tip end of the edge and `base_band_px` at its other end: that side has no
// edge at all, and the band's border is the strongest edge there (a shadow
// on the floor widens with the shaft's height above it).
cv::Mat HideLeftEdge(const TestFrame& f, double tip_band_px = 40, double base_band_px = 40) {
  cv::Mat bgr = f.bgr.clone();
  const cv::Point2d a(f.gt.edge_left.u0_px, f.gt.edge_left.v0_px), b(f.gt.edge_left.u1_px, f.gt.edge_left.v1_px);
  const cv::Point2d other(0.5 * (f.gt.edge_right.u0_px + f.gt.edge_right.u1_px),
                          0.5 * (f.gt.edge_right.v0_px + f.gt.edge_right.v1_px));
  cv::Point2d out(-(b - a).y, (b - a).x);
  out *= 1.0 / cv::norm(out);
  if ((other - a).dot(out) > 0) out = -out;
  cv::Scalar shaft_colour;
  {
    cv::Mat near_edge = cv::Mat::zeros(bgr.size(), CV_8U);
    for (int y = 0; y < bgr.rows; ++y)
      for (int x = 0; x < bgr.cols; ++x) {
        const double d = (cv::Point2d(x, y) - a).dot(out);
        if (d > -6 && d < -2 && f.labels.at<uint8_t>(y, x) == 1) near_edge.at<uint8_t>(y, x) = 255;
      }
    shaft_colour = cv::mean(bgr, near_edge);
  }
  const cv::Point2d along = (b - a) * (1.0 / cv::norm(b - a));
  for (int y = 0; y < bgr.rows; ++y)
    for (int x = 0; x < bgr.cols; ++x) {
      const double d = (cv::Point2d(x, y) - a).dot(out);
      const double t = std::clamp((cv::Point2d(x, y) - a).dot(along) / cv::norm(b - a), 0.0, 1.0);
      if (d > -0.5 && d < tip_band_px + t * (base_band_px - tip_band_px) && f.labels.at<uint8_t>(y, x) == 0)
        bgr.at<cv::Vec3b>(y, x) = cv::Vec3b(shaft_colour[0], shaft_colour[1], shaft_colour[2]);
    }
  return bgr;
}

// An incision estimator that has seen 200 earlier poses of the frames'
// motion, their axes measured at 2° per component. The incision is the
// point nearest the frames' true axes (they all pivot about it).
IncisionEstimator TrainedIncisionEstimator(const std::vector<TestFrame>& frames, Eigen::Vector3d* incision_out) {
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const TestFrame& f : frames) {
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - f.gt.axis_in_cam * f.gt.axis_in_cam.transpose();
    M += P;
    b += P * f.gt.tip_in_cam_mm;
  }
  const Eigen::Vector3d incision = M.ldlt().solve(b);
  if (incision_out) *incision_out = incision;
  IncisionEstimator estimator;
  Rng rng(17);
  for (int i = 0; i < 200; ++i) {
    const TestFrame& f = frames[i % frames.size()];
    const Eigen::Vector3d tip =
        f.gt.tip_in_cam_mm + Eigen::Vector3d(rng.Uniform(-20, 20), rng.Uniform(-20, 20), rng.Uniform(-20, 20));
    const Eigen::Vector3d u = (incision - tip).normalized(), e1 = u.unitOrthogonal(), e2 = u.cross(e1);
    estimator.Add(tip, (u + (2.0 * M_PI / 180) * (rng.Normal() * e1 + rng.Normal() * e2)).normalized());
  }
  return estimator;
}

// A scope close to the tool: the shaft leaves the frame within one point
// spacing of the tip, and the detector's one other point lies on the head's
// side. Its mirror image is outside the frame; the retry then searches from
// point 1 to where the mirrored direction leaves the frame, without the
// points' spacing (the clipped point is not at its index's distance), and
// keeps the pose only where the incision confirms it and the pair is as
// wide as the detector's shaft mask. The close view is
// made by cropping a clean frame across its shaft, 200 px from the tip (the
// crop's camera: the principal point moved with it; the camera frame, and
// so the incision, unchanged).
TEST(Geometry, ReflectRetryClipsAMirroredPointOutsideTheFrameToItsBorder) {
  CameraModel full;
  const auto frames = CleanTestFrames(12, 4, &full);
  ASSERT_GE(frames.size(), 4u);
  const IncisionEstimator incision = TrainedIncisionEstimator(frames, nullptr);
  ASSERT_TRUE(incision.has_estimate());
  const double shaft_in_view_px = 200;
  int tried = 0;
  for (const TestFrame& f : frames) {
    const cv::Point2d p1(f.gt.points[0].u_px, f.gt.points[0].v_px), p2(f.gt.points[1].u_px, f.gt.points[1].v_px);
    const cv::Point2d u = (p2 - p1) * (1.0 / cv::norm(p2 - p1));  // toward the handle
    // Crop across the shaft's dominant direction; the other one whole.
    const bool along_x = std::abs(u.x) >= std::abs(u.y);
    const double c = along_x ? p1.x : p1.y, uc = along_x ? u.x : u.y;
    const int extent = along_x ? f.bgr.cols : f.bgr.rows;
    const double border = c + shaft_in_view_px * uc;  // where the shaft leaves the crop
    const int lo = uc > 0 ? 0 : static_cast<int>(std::ceil(border));
    const int hi = uc > 0 ? static_cast<int>(std::floor(border)) : extent;
    if (lo < 0 || hi > extent || hi - lo < 600) continue;
    const cv::Rect crop = along_x ? cv::Rect(lo, 0, hi - lo, f.bgr.rows) : cv::Rect(0, lo, f.bgr.cols, hi - lo);
    const cv::Mat bgr = f.bgr(crop).clone();
    const cv::Matx33d& K = full.K();
    const CameraModel cam(crop.width, crop.height, K(0, 0), K(1, 1), K(0, 2) - crop.x, K(1, 2) - crop.y);
    const cv::Point2d q1 = p1 - cv::Point2d(crop.x, crop.y);
    // Distance along u from q1 to the crop's border on the shaft's side.
    const double shaft_side_px = (uc > 0 ? (hi - lo - 1) - (c - lo) : (c - lo)) / std::abs(uc);
    const double k = shaft_side_px + 20;  // the wrong point: its mirror 20 px outside
    const cv::Point2d wrong = q1 - k * u;
    if (wrong.x < 0 || wrong.y < 0 || wrong.x > bgr.cols - 1 || wrong.y > bgr.rows - 1) continue;
    ++tried;
    GeometryPipelineOptions o;
    // The frame as the tip stage left it: point 1 and the wrong point.
    auto tip_failed = [&](const IncisionEstimator* estimate) {
      GeometryWork work;
      work.incision = estimate;
      work.points = {q1, wrong};
      work.point_index = {0, 1};
      work.spacing_mm = 10.0;
      work.result.failed_stage = "tip";
      work.result.reason = "no shaft/head junction along the midline";
      return work;
    };
    // No incision estimate yet (a run's first poses): nothing to check the
    // pose against, so no retry from a clipped point.
    GeometryWork unchecked = tip_failed(nullptr);
    EXPECT_FALSE(GeometryReflectRetry(bgr, ShaftMaskView(), cam, o, nullptr, &unchecked));
    EXPECT_EQ(unchecked.result.failed_stage, "tip");  // the frame's own failure stands
    GeometryWork w = tip_failed(&incision);
    ASSERT_TRUE(GeometryReflectRetry(bgr, ShaftMaskView(), cam, o, nullptr, &w))
        << w.result.failed_stage << ": " << w.result.reason;
    ASSERT_EQ(w.points.size(), 2u);
    EXPECT_LT(cv::norm(w.points[0] - q1), 1e-9);
    // On the mirrored line, 4 px inside the border (4 / |uc| along it).
    EXPECT_NEAR(cv::norm(w.points[1] - q1), shaft_side_px - 4 / std::abs(uc), 1.0);
    EXPECT_LT(std::abs((w.points[1] - q1).cross(u)), 1e-6);
    EXPECT_EQ(w.spacing_mm, 0.0);
    const GeometryResult& r = w.result;
    ASSERT_TRUE(r.ok);
    EXPECT_TRUE(r.points_reflected);
    EXPECT_TRUE(r.incision_prior_used);
    EXPECT_LE(r.pose_incision_cost, 5.0);
    EXPECT_LT((r.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm(), 3.0);
    EXPECT_LT(std::acos(std::clamp(r.pose.axis_in_cam.dot(f.gt.axis_in_cam), -1.0, 1.0)) * 180 / M_PI, 1.5);
    // The detector's shaft mask across the pair: at 0.8 of the pair's width
    // (the network's mask is narrower than a close shaft) the pose stands;
    // at 1.25 times it the pair lies inside the shaft, and is refused by the
    // mask check itself (the width floor, 0.75 of the mask, lets it by).
    const double pair_width_px = EdgeDetector::PairWidthPx(r.edges.left, r.edges.right, w.points);
    for (const double mask_widths : {0.8, 1.25}) {
      cv::Mat mask(bgr.size(), CV_8U, cv::Scalar(0));
      cv::line(mask, q1, q1 + 2.0 * shaft_side_px * u, cv::Scalar(255),
               static_cast<int>(std::lround(mask_widths * pair_width_px)));
      GeometryWork masked = tip_failed(&incision);
      EXPECT_EQ(GeometryReflectRetry(bgr, ShaftMaskView(mask), cam, o, nullptr, &masked), mask_widths < 1.0)
          << "mask " << mask_widths << " pair widths: " << masked.result.failed_stage << ": " << masked.result.reason;
    }
    // Less of the shaft in view than the edge search needs: no retry.
    o.edges.min_length_px = shaft_side_px + 10;
    GeometryWork short_side = tip_failed(&incision);
    EXPECT_FALSE(GeometryReflectRetry(bgr, ShaftMaskView(), cam, o, nullptr, &short_side));
  }
  EXPECT_GE(tried, 3);
}

// Clean frames of one spiral (seed 5) and an estimator that has seen the
// shaft pivot about their incision (TrainedIncisionEstimator).
struct PivotingScene {
  CameraModel cam;
  std::vector<TestFrame> frames;
  IncisionEstimator estimator;
};
PivotingScene CleanPivotingScene() {
  PivotingScene scene;
  scene.frames = CleanTestFrames(6, 5, &scene.cam);
  scene.estimator = TrainedIncisionEstimator(scene.frames, nullptr);
  return scene;
}

// A dark shaft against its own shadow has no edge on that side. Painting the
// surround beyond the left edge in the shaft's own colour removes that edge;
// with the point spacing known, the mirror retry takes the right edge's mirror
// image about the points' line as the left and recovers the pose.
TEST(Geometry, MirrorRetryRecoversAShaftSideWithoutAnEdge) {
  CameraModel cam;
  const auto frames = CleanTestFrames(6, 5, &cam);
  ASSERT_GE(frames.size(), 4u);
  int recovered = 0, checked = 0;
  double worst_with_mm = 0, sum_without_mm = 0;
  for (const TestFrame& f : frames) {
    if (!f.gt.edges_valid) continue;
    const cv::Mat bgr = HideLeftEdge(f);
    std::vector<cv::Point2d> pts;
    for (const auto& p : f.gt.points) pts.emplace_back(p.u_px, p.v_px);
    const std::vector<int> idx = {0, 1, 2, 3, 4};
    GeometryPipelineOptions o;
    o.edges.weak_side_ratio = 0;  // no mirror from the search itself: the retry alone
    // Nor the second chance: the paint leaves a faint step at the hidden
    // edge that the added brightness edges often find (their own test:
    // APairOffThePointsLineTakesTheSecondChance).
    o.second_chance_asymmetry_px = 0;
    const GeometryResult with = RunGeometry(bgr, pts, cam, o, idx, 10.0);
    o.mirror_retry_residual_px = 0;
    const GeometryResult without = RunGeometry(bgr, pts, cam, o, idx, 10.0);
    ++checked;
    ASSERT_TRUE(with.ok) << with.reason;
    const double e_with = (with.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm();
    worst_with_mm = std::max(worst_with_mm, e_with);
    sum_without_mm += without.ok ? (without.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm() : 100.0;
    recovered += with.mirrored_pair && e_with < 2.0;
  }
  ASSERT_GE(checked, 4);
  RecordProperty("worst_tip_error_with_retry_mm", std::to_string(worst_with_mm));
  RecordProperty("mean_tip_error_without_retry_mm", std::to_string(sum_without_mm / checked));
  EXPECT_EQ(recovered, checked);
  EXPECT_LT(worst_with_mm, 2.0);
  EXPECT_GT(sum_without_mm / checked, 3.0 * worst_with_mm);
}

// The edges alone give the axis's tilt toward the camera from the two lines'
// small convergence; points at a known spacing pin the foreshortening. With
// exact points, fusing them must not lose accuracy and must bring the axis
// within a fraction of a degree.
TEST(Geometry, FusingThePointsSpacingSharpensTheAxis) {
  CameraModel cam;
  const auto frames = CleanTestFrames(8, 6, &cam);
  ASSERT_GE(frames.size(), 5u);
  double deg_edges = 0, deg_fused = 0, mm_edges = 0, mm_fused = 0, worst_fused_deg = 0;
  int n = 0;
  for (const TestFrame& f : frames) {
    std::vector<cv::Point2d> pts;
    for (const auto& p : f.gt.points) pts.emplace_back(p.u_px, p.v_px);
    const std::vector<int> idx = {0, 1, 2, 3, 4};
    GeometryPipelineOptions o;
    o.fuse_points_sigma_px = 0.5;
    const GeometryResult fused = RunGeometry(f.bgr, pts, cam, o, idx, 10.0);
    o.fuse_points_sigma_px = 0;
    const GeometryResult edges = RunGeometry(f.bgr, pts, cam, o, idx, 10.0);
    ASSERT_TRUE(fused.ok && edges.ok) << fused.reason << edges.reason;
    auto deg = [&](const GeometryResult& r) {
      return std::acos(std::clamp(r.pose.axis_in_cam.dot(f.gt.axis_in_cam), -1.0, 1.0)) * 180 / M_PI;
    };
    deg_edges += deg(edges);
    deg_fused += deg(fused);
    worst_fused_deg = std::max(worst_fused_deg, deg(fused));
    mm_edges += (edges.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm();
    mm_fused += (fused.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm();
    ++n;
  }
  RecordProperty("mean_axis_error_edges_deg", std::to_string(deg_edges / n));
  RecordProperty("mean_axis_error_fused_deg", std::to_string(deg_fused / n));
  RecordProperty("mean_tip_error_edges_mm", std::to_string(mm_edges / n));
  RecordProperty("mean_tip_error_fused_mm", std::to_string(mm_fused / n));
  EXPECT_LT(deg_fused, 0.5 * deg_edges);
  EXPECT_LT(mm_fused, mm_edges);
  EXPECT_LT(worst_fused_deg, 0.2);
}

TEST(Geometry, TheIncisionPriorSharpensTheAxisFromNoisyEdges) {
  CameraModel cam;
  const auto frames = CleanTestFrames(8, 6, &cam);
  ASSERT_GE(frames.size(), 5u);
  Eigen::Vector3d incision;
  const IncisionEstimator estimator = TrainedIncisionEstimator(frames, &incision);
  ASSERT_TRUE(estimator.has_estimate());
  double deg_free = 0, deg_prior = 0, mm_free = 0, mm_prior = 0;
  int n = 0;
  for (const TestFrame& f : frames) {
    // Sensor noise makes the edge lines, and so the axis's tilt, uncertain.
    cv::Mat noisy = f.bgr.clone(), noise(f.bgr.size(), CV_16SC3);
    cv::theRNG().state = 1234 + n;
    cv::randn(noise, cv::Scalar::all(0), cv::Scalar::all(25));
    f.bgr.convertTo(noisy, CV_16SC3);
    noisy += noise;
    noisy.convertTo(noisy, CV_8UC3);
    std::vector<cv::Point2d> pts;
    for (const auto& p : f.gt.points) pts.emplace_back(p.u_px, p.v_px);
    GeometryPipelineOptions o;
    // Learned points: no spacing, so no point fusion; the prior alone.
    const GeometryResult free = RunGeometry(noisy, pts, cam, o);
    const GeometryResult prior = RunGeometry(noisy, pts, cam, o, {}, 0.0, cv::Mat(), &estimator);
    ASSERT_TRUE(free.ok && prior.ok) << free.reason << prior.reason;
    EXPECT_FALSE(free.incision_prior_used);
    EXPECT_TRUE(prior.incision_prior_used);
    // pose_without_prior is the pose without the prior: what the estimator learns from.
    EXPECT_EQ((prior.pose_without_prior.axis_in_cam - free.pose.axis_in_cam).norm(), 0.0);
    auto deg = [&](const GeometryResult& r) {
      return std::acos(std::clamp(r.pose.axis_in_cam.dot(f.gt.axis_in_cam), -1.0, 1.0)) * 180 / M_PI;
    };
    deg_free += deg(free);
    deg_prior += deg(prior);
    mm_free += (free.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm();
    mm_prior += (prior.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm();
    ++n;
  }
  RecordProperty("mean_axis_error_free_deg", std::to_string(deg_free / n));
  RecordProperty("mean_axis_error_prior_deg", std::to_string(deg_prior / n));
  RecordProperty("mean_tip_error_free_mm", std::to_string(mm_free / n));
  RecordProperty("mean_tip_error_prior_mm", std::to_string(mm_prior / n));
  RecordProperty("incision_error_mm", std::to_string((estimator.incision_in_cam_mm() - incision).norm()));
  EXPECT_LT(deg_prior, 0.3 * deg_free);  // measured: 1.00° -> 0.13°
  EXPECT_LT(mm_prior, mm_free);          // 0.67 -> 0.28 mm
}

// Learned points (no spacing) and a side without an edge: the pair takes the
// border of the widening band beyond it, its midline strays from the points'
// line, and of the mirrored pairs the one whose axis points at the incision
// recovers the pose (the band's border is not the shaft's silhouette: its
// convergence, and so the wrong pair's tilt, disagree with the incision).
TEST(Geometry, MirrorByAsymmetryRecoversASideWithoutAnEdgeForLearnedPoints) {
  const PivotingScene scene = CleanPivotingScene();
  ASSERT_GE(scene.frames.size(), 4u);
  ASSERT_TRUE(scene.estimator.has_estimate());
  const auto& [cam, frames, estimator] = scene;
  int checked = 0, mirrored = 0, by_incision = 0;
  double worst_with_mm = 0, sum_without_mm = 0, worst_rechecked_mm = 0;
  for (const TestFrame& f : frames) {
    if (!f.gt.edges_valid) continue;
    const cv::Mat bgr = HideLeftEdge(f, 15, 45);
    std::vector<cv::Point2d> pts;
    for (const auto& p : f.gt.points) pts.emplace_back(p.u_px, p.v_px);
    // As with the learned detector, its shaft mask bounds the pair's width
    // (else the specular stripe's two edges pass for the shaft's).
    const cv::Mat mask = f.labels == 1;
    GeometryPipelineOptions o;
    o.edges.weak_side_ratio = 0;  // no mirror from the search itself
    o.second_chance_asymmetry_px = 0;  // nor the second chance (see MirrorRetryRecoversAShaftSideWithoutAnEdge)
    // Nor the pair's recheck by the incision: the mirror rule alone is judged
    // here (the recheck, with its own mirrored candidates, recovers these
    // frames too: 1.04 mm mean without the rule).
    o.incision_pair_recheck_cost = 0;
    const GeometryResult with = RunGeometry(bgr, pts, cam, o, {}, 0.0, mask, &estimator);
    o.mirror_asymmetry_px = 0;
    const GeometryResult without = RunGeometry(bgr, pts, cam, o, {}, 0.0, mask, &estimator);
    // Without the rule but with the recheck: its mirrored candidates (each
    // side of each searched pair with its mirror image) find the pair too.
    o.incision_pair_recheck_cost = GeometryPipelineOptions().incision_pair_recheck_cost;
    const GeometryResult rechecked = RunGeometry(bgr, pts, cam, o, {}, 0.0, mask, &estimator);
    ++checked;
    ASSERT_TRUE(with.ok) << with.reason;
    ASSERT_TRUE(rechecked.ok) << rechecked.reason;
    mirrored += with.mirrored_pair;
    by_incision += rechecked.pair_chosen_by_incision;
    worst_with_mm = std::max(worst_with_mm, (with.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm());
    worst_rechecked_mm = std::max(worst_rechecked_mm, (rechecked.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm());
    sum_without_mm += without.ok ? (without.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm() : 100.0;
  }
  ASSERT_GE(checked, 4);
  RecordProperty("worst_tip_error_with_mm", std::to_string(worst_with_mm));
  RecordProperty("mean_tip_error_without_mm", std::to_string(sum_without_mm / checked));
  RecordProperty("worst_tip_error_rechecked_mm", std::to_string(worst_rechecked_mm));
  EXPECT_EQ(mirrored, checked);
  EXPECT_LT(worst_with_mm, 2.0);
  EXPECT_GT(sum_without_mm / checked, 3.0 * worst_with_mm);
  EXPECT_EQ(by_incision, checked);
  EXPECT_LT(worst_rechecked_mm, 3.0);
}

TEST(Geometry, LearnedMaskWidthRefusesTheSpecularStripesPair) {
  // A dark grey shaft (60 px wide) over a darker floor leaves weak edges or
  // none; its bright specular stripe (16 px) leaves two strong ones. Without
  // the spacing, the only width bound is the learned mask's.
  CameraModel cam = CameraModel::FromHorizontalFov(1920, 1080, 70);
  cv::Mat mask(1080, 1920, CV_8U, cv::Scalar(0));
  cv::rectangle(mask, cv::Rect(0, 474, 1300, 52), cv::Scalar(255), cv::FILLED);  // a little narrow, as learned masks are
  const std::vector<cv::Point2d> pts = {{1200, 500}, {1000, 500}, {800, 500}, {600, 500}, {400, 500}};
  for (const int shaft_grey : {16, 9}) {
    cv::Mat img(1080, 1920, CV_8UC3, cv::Scalar(8, 8, 8));
    cv::rectangle(img, cv::Rect(0, 470, 1300, 60), cv::Scalar::all(shaft_grey), cv::FILLED);
    cv::rectangle(img, cv::Rect(0, 492, 1300, 16), cv::Scalar(230, 230, 230), cv::FILLED);
    GeometryPipelineOptions o;
    o.mask_width_floor = 0;
    const GeometryResult free = RunGeometry(img, pts, cam, o, {}, 0.0, mask);
    ASSERT_TRUE(free.edges.ok);  // the stripe's pair: a shaft 16 px wide, far too deep
    EXPECT_LT(std::abs(free.edges.left.tip_px.y - free.edges.right.tip_px.y), 25);
    o.mask_width_floor = 0.75;
    const GeometryResult floored = RunGeometry(img, pts, cam, o, {}, 0.0, mask);
    if (shaft_grey == 16) {
      // 8 grey levels above the floor: the brightness second chance finds the shaft's own edges.
      ASSERT_TRUE(floored.edges.ok) << floored.reason;
      EXPECT_NEAR(std::abs(floored.edges.left.tip_px.y - floored.edges.right.tip_px.y), 60, 3);
    } else {
      // 1 grey level: nothing to find; refused, not the stripe.
      EXPECT_FALSE(floored.ok);
      EXPECT_EQ(floored.failed_stage, "edges");
      EXPECT_NE(floored.reason.find("39 px wide"), std::string::npos) << floored.reason;  // 0.75 x 52 px
    }
  }
}

// The shaft pointed at the scope: the learned points run on toward the
// scope, where the shaft is far wider, and the mask's width measured along
// them (here 100 px) asks for pairs of 75 px where the shaft's are 60.
// The second search at half the mask's width finds the shaft's pair.
TEST(Geometry, APairNarrowerThanTheMasksFloorIsFoundOnTheSecondSearch) {
  CameraModel cam = CameraModel::FromHorizontalFov(1920, 1080, 70);
  cv::Mat img(1080, 1920, CV_8UC3, cv::Scalar(40, 40, 170));
  cv::rectangle(img, cv::Rect(0, 470, 1300, 60), cv::Scalar::all(30), cv::FILLED);
  cv::Mat mask(1080, 1920, CV_8U, cv::Scalar(0));
  cv::rectangle(mask, cv::Rect(0, 450, 1300, 100), cv::Scalar(255), cv::FILLED);
  const std::vector<cv::Point2d> pts = {{1200, 500}, {1000, 500}, {800, 500}, {600, 500}, {400, 500}};
  GeometryPipelineOptions o;
  o.width_floor_mask_fallback = 0;
  const GeometryResult refused = RunGeometry(img, pts, cam, o, {}, 0.0, mask);
  EXPECT_FALSE(refused.ok);
  EXPECT_EQ(refused.failed_stage, "edges");
  EXPECT_NE(refused.reason.find("75 px wide"), std::string::npos) << refused.reason;  // 0.75 x 100 px
  o.width_floor_mask_fallback = 0.5;
  const GeometryResult found = RunGeometry(img, pts, cam, o, {}, 0.0, mask);
  ASSERT_TRUE(found.edges.ok) << found.reason;
  EXPECT_TRUE(found.width_floor_lowered);
  EXPECT_NEAR(EdgeDetector::PairWidthPx(found.edges.left, found.edges.right, pts), 60, 2);
  EXPECT_LT(EdgeDetector::MidlineOffsetPx(found.edges.left, found.edges.right, pts), 1.5);
}

// A dark shaft on dark red tissue whose outline the edge image holds only
// in pieces, as on the real in-vivo frames 157-196 (soft, compressed video
// upscaled 3.3x: the sides' best segments scored 0.011-0.019). The edge
// stage runs on an F' made by hand: each side of the shaft (rows 470-530)
// drawn only along 20 px of every 200, after the second chance (so that
// its brightness edges, which would find this clean step, add nothing).
// Each side then scores under edges.min_score, and the last search, at
// faint_edges_min_score, finds the pair; with it off the frame has none.
TEST(Geometry, SidesTooFaintForTheSearchAreFoundByItsLastSearch) {
  cv::Mat img(1080, 1920, CV_8UC3, cv::Scalar(40, 40, 120));
  cv::rectangle(img, cv::Rect(0, 470, 1300, 60), cv::Scalar::all(45), cv::FILLED);
  const std::vector<cv::Point2d> pts = {{1200, 500}, {1000, 500}, {800, 500}, {600, 500}, {400, 500}};
  auto edge_stage = [&](const cv::Mat& f_prime, const GeometryPipelineOptions& o) {
    GeometryWork w;
    w.points = pts;
    w.point_index = {0, 1, 2, 3, 4};
    EXPECT_TRUE(GeometryContourStage(img, ShaftMaskView(), o, &w));
    if (!f_prime.empty()) {
      w.contour.edges = f_prime;
      w.contour.brightness_added = true;
    }
    GeometryEdgeStage(o, &w);
    return w.result;
  };
  cv::Mat pieces(img.size(), CV_8U, cv::Scalar(0));
  for (int x = 0; x < 1300; x += 200) {
    cv::line(pieces, {x, 470}, {x + 19, 470}, cv::Scalar(255));
    cv::line(pieces, {x, 529}, {x + 19, 529}, cv::Scalar(255));
  }
  GeometryPipelineOptions o;
  o.faint_edges_min_score = 0;
  const GeometryResult refused = edge_stage(pieces, o);
  EXPECT_FALSE(refused.edges.ok);
  EXPECT_EQ(refused.failed_stage, "edges");
  EXPECT_NE(refused.reason.find("no edge pair found"), std::string::npos) << refused.reason;
  o.faint_edges_min_score = 0.01;
  const GeometryResult found = edge_stage(pieces, o);
  ASSERT_TRUE(found.edges.ok) << found.reason;
  EXPECT_TRUE(found.faint_edges);
  RecordProperty("side_scores", std::to_string(found.edges.left_score) + " " + std::to_string(found.edges.right_score));
  EXPECT_LT(std::max(found.edges.left_score, found.edges.right_score), o.edges.min_score);
  EXPECT_GE(std::min(found.edges.left_score, found.edges.right_score), o.faint_edges_min_score);
  // The sides refined on the frame's step: rows 469.5 and 529.5 (pixel centres).
  EXPECT_NEAR(EdgeDetector::PairWidthPx(found.edges.left, found.edges.right, pts), 60, 1);
  EXPECT_LT(EdgeDetector::MidlineOffsetPx(found.edges.left, found.edges.right, pts), 1.0);
  // The frame's own edges, whole: the first search finds the sides.
  const GeometryResult whole = edge_stage(cv::Mat(), o);
  ASSERT_TRUE(whole.edges.ok) << whole.reason;
  EXPECT_FALSE(whole.faint_edges);
  EXPECT_GE(std::min(whole.edges.left_score, whole.edges.right_score), o.edges.min_score);
  // Its floor must lie under the first searches' (else it would search for nothing new).
  EXPECT_NO_THROW(o.Check());
  o.faint_edges_min_score = o.edges.min_score;
  EXPECT_THROW(o.Check(), InputError);
  o.faint_edges_min_score = 0;
  EXPECT_NO_THROW(o.Check());
}

TEST(Geometry, APairOffThePointsLineTakesTheSecondChance) {
  // A dark shaft (rows 470-530) on red tissue, with a grey strip along its
  // lower side (rows 530-560): the colour edges are the shaft's upper border
  // and the strip's lower one, a pair 90 px wide centred 15 px off the
  // points' line. The shaft's lower border is a brightness step only.
  CameraModel cam = CameraModel::FromHorizontalFov(1920, 1080, 70);
  cv::Mat img(1080, 1920, CV_8UC3, cv::Scalar(40, 40, 170));
  cv::rectangle(img, cv::Rect(0, 530, 1300, 30), cv::Scalar::all(60), cv::FILLED);
  cv::rectangle(img, cv::Rect(0, 470, 1300, 60), cv::Scalar::all(40), cv::FILLED);
  const std::vector<cv::Point2d> pts = {{1200, 500}, {1000, 500}, {800, 500}, {600, 500}, {400, 500}};
  auto lower_and_upper = [](const GeometryResult& r) {
    const double a = 0.5 * (r.edges.left.tip_px.y + r.edges.left.base_px.y);
    const double b = 0.5 * (r.edges.right.tip_px.y + r.edges.right.base_px.y);
    return std::make_pair(std::max(a, b), std::min(a, b));
  };
  GeometryPipelineOptions o;
  o.second_chance_asymmetry_px = 0;  // only when no pair is found: the strip's border stays
  const GeometryResult kept = RunGeometry(img, pts, cam, o);
  ASSERT_TRUE(kept.edges.ok) << kept.reason;
  EXPECT_NEAR(lower_and_upper(kept).first, 560, 3);
  o.second_chance_asymmetry_px = 6;
  const GeometryResult retried = RunGeometry(img, pts, cam, o);
  ASSERT_TRUE(retried.edges.ok) << retried.reason;
  EXPECT_NEAR(lower_and_upper(retried).first, 530, 1.5);
  EXPECT_NEAR(lower_and_upper(retried).second, 470, 1.5);
  EXPECT_LT(EdgeDetector::MidlineOffsetPx(retried.edges.left, retried.edges.right, pts), 1.5);
}

// Learned points (no spacing, no mask): a decoy pair the search prefers —
// a dark band twice the shaft's width painted under it, like a shadow
// cast on both sides — gives a pose far too near whose axis the incision
// prior cannot reconcile; the recheck (incision_pair_recheck_cost) takes the
// runner-up that fits the incision: the shaft's own pair.
TEST(Geometry, APairTheIncisionCannotReconcileGivesWayToARunnerUpThatFits) {
  const PivotingScene scene = CleanPivotingScene();
  ASSERT_GE(scene.frames.size(), 4u);
  ASSERT_TRUE(scene.estimator.has_estimate());
  const auto& [cam, frames, estimator] = scene;
  int checked = 0, decoyed = 0, rechecked = 0;
  double worst_with_mm = 0;
  for (const TestFrame& f : frames) {
    const cv::Mat bgr = WithDecoyBand(f);
    std::vector<cv::Point2d> pts;
    for (const auto& p : f.gt.points) pts.emplace_back(p.u_px, p.v_px);
    GeometryPipelineOptions o;
    o.mirror_asymmetry_px = 0;  // judged here: the recheck alone
    const GeometryResult with = RunGeometry(bgr, pts, cam, o, {}, 0.0, ShaftMaskView(), &estimator);
    o.incision_pair_recheck_cost = 0;
    const GeometryResult without = RunGeometry(bgr, pts, cam, o, {}, 0.0, ShaftMaskView(), &estimator);
    if (!without.ok) continue;
    ++checked;
    const double without_mm = (without.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm();
    decoyed += without_mm > 10;
    ASSERT_TRUE(with.ok) << with.reason;
    rechecked += with.pair_chosen_by_incision;
    const double with_mm = (with.pose.tip_in_cam_mm - f.gt.tip_in_cam_mm).norm();
    worst_with_mm = std::max(worst_with_mm, with_mm);
    // The clean frame: its pair fits (cost under 2 here), nothing rechecked,
    // the pose the same as with the recheck off.
    o.incision_pair_recheck_cost = GeometryPipelineOptions().incision_pair_recheck_cost;
    const GeometryResult clean = RunGeometry(f.bgr, pts, cam, o, {}, 0.0, ShaftMaskView(), &estimator);
    o.incision_pair_recheck_cost = 0;
    const GeometryResult clean_off = RunGeometry(f.bgr, pts, cam, o, {}, 0.0, ShaftMaskView(), &estimator);
    ASSERT_TRUE(clean.ok && clean_off.ok);
    EXPECT_FALSE(clean.pair_chosen_by_incision);
    EXPECT_LT(clean.pair_incision_cost, 2.0);
    EXPECT_EQ((clean.pose.tip_in_cam_mm - clean_off.pose.tip_in_cam_mm).norm(), 0.0);
  }
  ASSERT_GE(checked, 4);
  RecordProperty("worst_tip_error_with_mm", std::to_string(worst_with_mm));
  EXPECT_EQ(decoyed, checked);  // measured: 52-67 mm too near, every frame
  EXPECT_EQ(rechecked, checked);
  EXPECT_LT(worst_with_mm, 3.0);  // measured: 1.1-2.2 mm
}

// A pose the incision estimate has nothing to say about is not judged by
// it: here the estimate lies 20 mm up the shaft from the frame's own tip,
// inside IncisionOptions::min_distance_mm, where it gives no direction.
// Neither rechecked nor withheld (judged as infinitely costly, such poses
// were withheld as "at odds", 29 of 43 withheld poses on the real in-vivo
// frames); the pose is the one without any estimate.
TEST(Geometry, APoseTheIncisionCannotJudgeIsNeitherRecheckedNorWithheld) {
  CameraModel cam;
  const auto frames = CleanTestFrames(6, 5, &cam);
  ASSERT_GE(frames.size(), 4u);
  int checked = 0;
  for (const TestFrame& f : frames) {
    const Eigen::Vector3d near = f.gt.tip_in_cam_mm + 20.0 * f.gt.axis_in_cam;
    IncisionEstimator estimator;
    Rng rng(23);
    for (int i = 0; i < 200; ++i) {  // axes through `near` from tips 150-250 mm away
      const Eigen::Vector3d u = Eigen::Vector3d(rng.Uniform(-0.5, 0.5), rng.Uniform(-0.5, 0.5), -1).normalized();
      estimator.Add(near - rng.Uniform(150, 250) * u, u);
    }
    ASSERT_TRUE(estimator.has_estimate());
    ASSERT_LT((estimator.incision_in_cam_mm() - near).norm(), 1.0);
    std::vector<cv::Point2d> pts;
    for (const auto& p : f.gt.points) pts.emplace_back(p.u_px, p.v_px);
    GeometryPipelineOptions o;
    o.max_pose_incision_cost = 1e-6;  // any judged pose would be withheld
    const GeometryResult with = RunGeometry(f.bgr, pts, cam, o, {}, 0.0, ShaftMaskView(), &estimator);
    const GeometryResult none = RunGeometry(f.bgr, pts, cam, o, {}, 0.0, ShaftMaskView(), nullptr);
    if (!none.ok) continue;
    ++checked;
    ASSERT_TRUE(with.ok) << with.reason;
    EXPECT_FALSE(with.rejected_by_incision);
    EXPECT_FALSE(with.pair_chosen_by_incision);
    EXPECT_EQ(with.pair_incision_cost, -1);
    EXPECT_EQ(with.pose_incision_cost, -1);
    EXPECT_FALSE(with.incision_prior_used);
    EXPECT_EQ((with.pose.tip_in_cam_mm - none.pose.tip_in_cam_mm).norm(), 0.0);
    EXPECT_EQ((with.pose.axis_in_cam - none.pose.axis_in_cam).norm(), 0.0);
  }
  EXPECT_GE(checked, 4);
}

// The same decoy with the recheck off: max_pose_incision_cost withholds
// every decoyed pose (the pair still at odds with the incision) and keeps
// its pose without the prior learnable; the clean frames pass untouched,
// and with the recheck on the runner-up it takes passes too.
TEST(Geometry, APoseTheIncisionCannotReconcileIsWithheldButStillLearnedFrom) {
  const PivotingScene scene = CleanPivotingScene();
  ASSERT_GE(scene.frames.size(), 4u);
  const auto& [cam, frames, estimator] = scene;
  int checked = 0;
  for (const TestFrame& f : frames) {
    const cv::Mat bgr = WithDecoyBand(f);
    std::vector<cv::Point2d> pts;
    for (const auto& p : f.gt.points) pts.emplace_back(p.u_px, p.v_px);
    GeometryPipelineOptions o;
    o.mirror_asymmetry_px = 0;
    o.incision_pair_recheck_cost = 0;
    const GeometryResult given = RunGeometry(bgr, pts, cam, o, {}, 0.0, ShaftMaskView(), &estimator);
    if (!given.ok) continue;
    ++checked;
    EXPECT_FALSE(given.rejected_by_incision);
    o.max_pose_incision_cost = 30;
    const GeometryResult withheld = RunGeometry(bgr, pts, cam, o, {}, 0.0, ShaftMaskView(), &estimator);
    EXPECT_GT(withheld.pose_incision_cost, 30.0);  // the decoy: 52-67 mm too near
    EXPECT_FALSE(withheld.ok);
    EXPECT_TRUE(withheld.rejected_by_incision);
    EXPECT_EQ(withheld.failed_stage, "pose");
    EXPECT_NE(withheld.reason.find("at odds with the incision"), std::string::npos) << withheld.reason;
    ASSERT_TRUE(withheld.pose_without_prior.ok);
    EXPECT_EQ((withheld.pose_without_prior.tip_in_cam_mm - given.pose_without_prior.tip_in_cam_mm).norm(), 0.0);
    // The recheck on: its runner-up fits (cost < 10) and stands.
    o.incision_pair_recheck_cost = GeometryPipelineOptions().incision_pair_recheck_cost;
    const GeometryResult rechecked = RunGeometry(bgr, pts, cam, o, {}, 0.0, ShaftMaskView(), &estimator);
    ASSERT_TRUE(rechecked.ok) << rechecked.reason;
    EXPECT_TRUE(rechecked.pair_chosen_by_incision);
    EXPECT_LT(rechecked.pose_incision_cost, o.incision_pair_recheck_cost);
    // A clean frame passes, its pose unchanged by the rule.
    const GeometryResult clean = RunGeometry(f.bgr, pts, cam, o, {}, 0.0, ShaftMaskView(), &estimator);
    o.max_pose_incision_cost = 0;
    const GeometryResult clean_off = RunGeometry(f.bgr, pts, cam, o, {}, 0.0, ShaftMaskView(), &estimator);
    ASSERT_TRUE(clean.ok && clean_off.ok) << clean.reason;
    EXPECT_LT(clean.pose_incision_cost, 2.0);
    EXPECT_EQ((clean.pose.tip_in_cam_mm - clean_off.pose.tip_in_cam_mm).norm(), 0.0);
  }
  EXPECT_GE(checked, 4);
}

TEST(Geometry, NoPointsOrNoToolGiveNoPoseWithAReason) {
  CameraModel cam = CameraModel::FromHorizontalFov(1920, 1080, 70);
  cv::Mat blank(1080, 1920, CV_8UC3, cv::Scalar(120, 120, 120));
  GeometryPipelineOptions o;
  GeometryResult r = RunGeometry(blank, {}, cam, o);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.failed_stage, "detect");
  r = RunGeometry(blank, {{500, 500}, {700, 400}, {900, 300}}, cam, o);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.failed_stage, "edges");
  EXPECT_TRUE(r.pose.tip_in_cam_mm.allFinite());
}

TEST(Evaluate, WritesPerFrameAndSummaryWithTheDocumentedKeys) {
  GeneratorOptions g;
  g.frames = 3;
  g.scopes.resize(1);
  g.image_width = 960;
  g.image_height = 540;
  const std::string data = (std::filesystem::temp_directory_path() / "lapose_eval_data").string();
  const std::string out = (std::filesystem::temp_directory_path() / "lapose_eval_out").string();
  std::filesystem::remove_all(data);
  ASSERT_TRUE(GenerateDataset(g, data, true, false).complete);
  GeometryPipelineOptions p;
  p.edges.lambda_shift_px = 40;
  const Json s = Evaluate(Dataset::Open(data), EvalOptions{}, p, out, false);
  EXPECT_EQ(s["frames"].get<int>(), 3);
  for (const char* k : {"frames_with_pose", "detection_rate", "error_mm", "orientation_error_deg", "stage_ms",
                        "tip_reprojection_px", "pose_point_error_px", "incision", "tip"})
    EXPECT_TRUE(s.contains(k)) << k;
  EXPECT_TRUE(s["tip"]["rim_fit"].get<bool>());
  EXPECT_LE(s["tip"]["rim_fitted"].get<int>(), s["tip"]["junctions"].get<int>());
  // Three clean frames: the pose's tip projects within a few px of point 1,
  // and the pose's own point 1 is that same projection.
  if (s["frames_with_pose"].get<int>() > 0) {
    EXPECT_LT(s["tip_reprojection_px"]["median"].get<double>(), 5.0);
    EXPECT_GT(s["tip"]["rim_fitted"].get<int>(), 0);
    EXPECT_NEAR(s["pose_point_error_px"]["p1"]["mean"].get<double>(), s["tip_reprojection_px"]["mean"].get<double>(),
                1e-9);
    EXPECT_LT(s["pose_point_error_px"]["p2"]["median"].get<double>(), 10.0);
    // "all" pools the five points: its mean lies within theirs.
    double lo = 1e9, hi = -1e9;
    for (int k = 1; k <= 5; ++k) {
      const Json& e = s["pose_point_error_px"]["p" + std::to_string(k)]["mean"];
      if (e.is_null()) continue;
      lo = std::min(lo, e.get<double>());
      hi = std::max(hi, e.get<double>());
    }
    const double all = s["pose_point_error_px"]["all"]["mean"].get<double>();
    EXPECT_GE(all, lo - 1e-9);
    EXPECT_LE(all, hi + 1e-9);
    // per_frame.csv's last five columns: points 2-5 as the pose places them
    // (their means are the summary's) and point 5's error along the shaft
    // (no larger than its whole error).
    std::ifstream csv(std::filesystem::path(out) / "per_frame.csv");
    std::string line;
    ASSERT_TRUE(std::getline(csv, line));
    EXPECT_NE(line.find(",pose_p2_err_px,pose_p3_err_px,pose_p4_err_px,pose_p5_err_px,pose_p5_along_px"),
              std::string::npos);
    EXPECT_EQ(line.rfind("pose_p5_along_px"), line.size() - std::string("pose_p5_along_px").size());
    double sum[4] = {0, 0, 0, 0};
    int n[4] = {0, 0, 0, 0};
    while (std::getline(csv, line)) {
      std::vector<std::string> f;
      std::stringstream ss(line);
      for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
      if (!line.empty() && line.back() == ',') f.push_back("");
      ASSERT_GE(f.size(), 5u);
      const size_t last = f.size() - 5;
      for (int k = 0; k < 4; ++k)
        if (!f[last + k].empty()) {
          sum[k] += std::stod(f[last + k]);
          ++n[k];
        }
      if (!f[last + 3].empty() && !f[last + 4].empty()) {
        EXPECT_LE(std::abs(std::stod(f[last + 4])), std::stod(f[last + 3]) + 1e-4);
      }
    }
    for (int k = 0; k < 4; ++k) {
      const Json& e = s["pose_point_error_px"]["p" + std::to_string(k + 2)];
      ASSERT_EQ(n[k] == 0, e["mean"].is_null()) << "point " << k + 2;
      if (n[k] == 0) continue;
      EXPECT_NEAR(sum[k] / n[k], e["mean"].get<double>(), 1e-3) << "point " << k + 2;
    }
  }
  for (const char* k : {"x", "y", "z", "euclid"}) EXPECT_TRUE(s["error_mm"][k].contains("p95"));
  for (const char* k : {"detect", "contour", "edges", "tip", "pose"}) EXPECT_TRUE(s["stage_ms"][k].contains("mean"));
  EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(out) / "per_frame.csv"));
  EXPECT_FALSE(FormatSummary(s).empty());
  EvalOptions bad;
  bad.detector = "";
  EXPECT_THROW(bad.Check(), InputError);
  // A learned detector that is not there: refused before any frame is read.
  EvalOptions missing;
  missing.detector = (std::filesystem::path(out) / "no-such-model.onnx").string();
  EXPECT_THROW(Evaluate(Dataset::Open(data), missing, GeometryPipelineOptions(), out, false), InputError);
  GeometryPipelineOptions seg;
  seg.contour.variant = ContourVariant::kSegmentation;
  EXPECT_THROW(Evaluate(Dataset::Open(data), EvalOptions(), seg, out, false), InputError);  // the oracle has no mask
}

// --incision-whole-run: a first pass places the incision from every frame,
// so the measured pass fuses the warm-up frames too (a causal run cannot).
TEST(Evaluate, TheWholeRunIncisionReachesTheFirstFrames) {
  GeneratorOptions g;
  g.frames = 16;
  g.sequence_frames = 16;
  g.scopes.resize(1);
  g.image_width = 960;
  g.image_height = 540;
  const std::string data = (std::filesystem::temp_directory_path() / "lapose_eval_whole_run").string();
  const std::string out = data + "_out";
  std::filesystem::remove_all(data);
  ASSERT_TRUE(GenerateDataset(g, data, true, false).complete);
  GeometryPipelineOptions p;
  p.incision.min_frames = 8;
  p.incision.max_direction_sigma_deg = 90;  // place it from these few frames
  EvalOptions causal, whole;
  causal.oracle_noise_px = whole.oracle_noise_px = 0.5;
  whole.incision_whole_run = true;
  const Json c = Evaluate(Dataset::Open(data), causal, p, out + "_c", false);
  const Json w = Evaluate(Dataset::Open(data), whole, p, out + "_w", false);
  ASSERT_GE(w["frames_with_pose"].get<int>(), 12);
  EXPECT_FALSE(c["incision"]["whole_run"].get<bool>());
  EXPECT_TRUE(w["incision"]["whole_run"].get<bool>());
  const int causal_fused = c["incision"]["frames_with_prior"].get<int>();
  const int whole_fused = w["incision"]["frames_with_prior"].get<int>();
  RecordProperty("causal_fused", causal_fused);
  RecordProperty("whole_fused", whole_fused);
  EXPECT_LE(causal_fused, c["frames_with_pose"].get<int>() - p.incision.min_frames);
  EXPECT_EQ(whole_fused, w["frames_with_pose"].get<int>());
  EXPECT_EQ(w["incision"]["scopes"][0]["stretches"].get<int>(), 1);
}

}  // namespace
}  // namespace lapose
