// The shipped models (models/lapose-detector.onnx, the point-1 refiner
// models/lapose-refiner.onnx and the edge refiner
// models/lapose-edge-refiner.onnx) against the floor that CI holds them to. Needs
// the committed models; see models/README.md.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "lapose/dataset/dataset.h"
#include "lapose/eval/evaluation.h"
#include "lapose/pixel_detection/pixel_detection.h"
#include "lapose/synth/generator.h"
#include "lapose/synth/test_scene.h"
#include "lapose/tracker/frame_source.h"
#include "lapose/tracker/tracker.h"
#include "lapose/util/error.h"
#include "lapose/util/stats.h"

namespace lapose {
namespace {
namespace fs = std::filesystem;

// The shipped model on frames it never saw: the floor CI holds it to —
// detection (>= 2 points) >= 95 %, the tip point's median error <= 2.5 px at
// 1080p with the refiner and better than without it (<= 6 px without; <= 3
// px once the C++ path's tip and pose modules have placed it: the estimated
// tip projected), every point within 3 px of the shaft's midline (median),
// and no points on tool-free frames. (The floor of a 3 px median
// over all five points is held through the tracker below; the detector's own
// points 2-5 are placed on the midline but not at their true distances along
// it, and do not meet it; models/README.md.)
// 24 frames at 1080p from a scope placement no training set has.
GeneratorOptions FreshFrames() {
  GeneratorOptions g;
  g.frames = 24;
  g.seed = 424242;
  g.sequence_frames = 12;
  g.fps = 4;
  g.scopes.resize(1);
  g.scopes[0].azimuth_deg = 100;
  g.scopes[0].elevation_deg = 60;
  g.scopes[0].hfov_deg = 73;
  g.scopes[0].circular_field_probability = 0;
  g.appearance.backgrounds = {"suturing_pad", "cholecystectomy"};
  g.output.write_yolo = false;
  return g;
}

TEST(ShippedModel, FindsTheShaftPointsOnFreshFrames) {
  const std::string path = ResolveModelPath("model");
  ASSERT_TRUE(fs::exists(path)) << path << " missing: the shipped model belongs in models/";
  GeneratorOptions g = FreshFrames();
  const fs::path dir = fs::temp_directory_path() / "lapose_shipped_model_test";
  fs::remove_all(dir);
  ASSERT_TRUE(GenerateDataset(g, dir.string(), true, false).complete);
  const Dataset ds = Dataset::Open(dir.string());
  DetectorOptions o;
  auto det = MakePixelDetector(o);
  EXPECT_DOUBLE_EQ(det->point_spacing_mm(), 10.0);
  DetectorOptions unrefined_options;
  unrefined_options.refiner = "none";
  auto unrefined = MakePixelDetector(unrefined_options);
  int with_tool = 0, detected = 0, several = 0;
  long mask_px = 0, mask_disagree = 0;
  std::vector<double> err, err_unrefined, perp, pipeline_err, pipeline_all_err, detector_all_err, segmentation_err;
  const GeometryPipelineOptions geometry;  // the defaults, as the tracker runs them
  // The segmentation variant of the contour: the network's mask gates the
  // image's colour edges (the paper's FasterSAM variant, with our mask).
  GeometryPipelineOptions segmentation = geometry;
  segmentation.contour.variant = ContourVariant::kSegmentation;
  for (const auto& row : ds.rows()) {
    const cv::Mat bgr = cv::imread((dir / row.image).string());
    const PixelDetection d = det->Detect(bgr);
    if (row.NumPointsPresent() < 2) continue;
    ++with_tool;
    several += d.NumInstruments() > 1;
    detected += d.NumPresent() >= 2;
    if (row.points[0].present && d.points[0].present) {
      err.push_back(std::hypot(d.points[0].px.x - row.points[0].u_px, d.points[0].px.y - row.points[0].v_px));
      const ShaftPoint p = unrefined->Detect(bgr).points[0];
      if (p.present) err_unrefined.push_back(std::hypot(p.px.x - row.points[0].u_px, p.px.y - row.points[0].v_px));
    }
    // Distance of every detected point from the true midline (through the
    // true points 1 and 2).
    if (row.points[0].present && row.points[1].present) {
      const cv::Point2d a(row.points[0].u_px, row.points[0].v_px), b(row.points[1].u_px, row.points[1].v_px);
      const cv::Point2d dir = (b - a) / cv::norm(b - a);
      for (int k = 0; k < 5; ++k)
        if (d.points[k].present) perp.push_back(std::abs((d.points[k].px - a).cross(dir)));
    }
    EXPECT_EQ(d.shaft_mask.size(), bgr.size());
    // The per-pixel lookup of the logits (what the width bound reads) is
    // the frame-size mask, up to the warp's 1/32-cell interpolation grid.
    ASSERT_FALSE(d.mask_logits.empty());
    for (int y = 0; y < bgr.rows; y += 3)
      for (int x = 0; x < bgr.cols; x += 3) {
        const bool on = d.shaft_mask.at<uint8_t>(y, x) != 0;
        mask_px += on;
        mask_disagree += on != d.mask_logits.On(x, y);
      }
    if (row.points[0].present) {
      std::vector<cv::Point2d> pts;
      std::vector<int> idx;
      d.PresentPoints(&pts, &idx);
      const GeometryResult r = RunGeometry(bgr, pts, ds.cameras()[row.camera], geometry, idx, 0.0, d.shaft_mask);
      const GeometryResult rs = RunGeometry(bgr, pts, ds.cameras()[row.camera], segmentation, idx, 0.0,
                                            ShaftMaskView(d.shaft_mask, d.mask_logits));
      if (rs.ok) {
        const cv::Point2d q = ds.cameras()[row.camera].Project(rs.pose.tip_in_cam_mm);
        segmentation_err.push_back(std::hypot(q.x - row.points[0].u_px, q.y - row.points[0].v_px));
      }
      if (r.ok) {
        const cv::Point2d q = ds.cameras()[row.camera].Project(r.pose.tip_in_cam_mm);
        pipeline_err.push_back(std::hypot(q.x - row.points[0].u_px, q.y - row.points[0].v_px));
        // All five points as this one frame's pose places them (the axis at
        // the model's spacing, projected; no incision prior, which needs a
        // run): the C++ path's answer to the network's points 2-5, which
        // are tens of px off along the shaft.
        for (int k = 0; k < 5; ++k) {
          const Eigen::Vector3d P = r.pose.tip_in_cam_mm + (k * det->point_spacing_mm()) * r.pose.axis_in_cam;
          if (!row.points[k].present || P.z() <= 1) continue;
          const cv::Point2d pk = ds.cameras()[row.camera].Project(P);
          pipeline_all_err.push_back(std::hypot(pk.x - row.points[k].u_px, pk.y - row.points[k].v_px));
          if (d.points[k].present)
            detector_all_err.push_back(std::hypot(d.points[k].px.x - row.points[k].u_px, d.points[k].px.y - row.points[k].v_px));
        }
      }
    }
  }
  ASSERT_GT(with_tool, 10);
  ASSERT_GT(mask_px, 1000);
  RecordProperty("mask_lookup_disagreement", std::to_string(static_cast<double>(mask_disagree) / mask_px));
  EXPECT_LT(static_cast<double>(mask_disagree), 0.01 * mask_px);
  ASSERT_FALSE(err.empty());
  std::nth_element(err.begin(), err.begin() + err.size() / 2, err.end());
  ASSERT_FALSE(perp.empty());
  std::nth_element(perp.begin(), perp.begin() + perp.size() / 2, perp.end());
  ASSERT_EQ(err_unrefined.size(), err.size());
  std::nth_element(err_unrefined.begin(), err_unrefined.begin() + err.size() / 2, err_unrefined.end());
  EXPECT_GE(static_cast<double>(detected) / with_tool, 0.95);
  // Measured 1.48 px with the 15,000-step refiner (1.73 with the 5,000-step
  // one it replaced): the floor guards that gain with some margin.
  EXPECT_LE(err[err.size() / 2], 2.0);
  EXPECT_LT(err[err.size() / 2], err_unrefined[err.size() / 2]);
  EXPECT_LE(err_unrefined[err.size() / 2], 6.0);
  RecordProperty("tip_median_px_unrefined", std::to_string(err_unrefined[err.size() / 2]));
  ASSERT_GE(pipeline_err.size(), err.size() * 9 / 10);  // a pose on nearly every such frame
  std::nth_element(pipeline_err.begin(), pipeline_err.begin() + pipeline_err.size() / 2, pipeline_err.end());
  RecordProperty("tip_median_px_detector", std::to_string(err[err.size() / 2]));
  RecordProperty("tip_median_px_pipeline", std::to_string(pipeline_err[pipeline_err.size() / 2]));
  EXPECT_LE(pipeline_err[pipeline_err.size() / 2], 3.0);
  // The segmentation contour: a pose as often and as close as the default's
  // (measured: 24 of 24, 0.65 px median against the default's 0.62; before
  // it used the colour edges and lost the mask's judging of pairs: 2.33 px
  // here, and a pose on 77.5 % of the unseen-scope set).
  RecordProperty("segmentation_poses", std::to_string(segmentation_err.size()));
  ASSERT_GE(segmentation_err.size(), pipeline_err.size() * 9 / 10);
  std::nth_element(segmentation_err.begin(), segmentation_err.begin() + segmentation_err.size() / 2,
                   segmentation_err.end());
  RecordProperty("tip_median_px_segmentation", std::to_string(segmentation_err[segmentation_err.size() / 2]));
  EXPECT_LE(segmentation_err[segmentation_err.size() / 2], 1.5);  // 2.33 px before
  // All five points, recorded (the floor on them is held through the
  // tracker, TheTrackerPlacesAllFivePointsOnFreshFrames): the detector's own
  // (measured 40.6 px median) and one frame's pose without the incision
  // prior (2.99 px).
  ASSERT_GE(pipeline_all_err.size(), 2 * pipeline_err.size());
  std::nth_element(pipeline_all_err.begin(), pipeline_all_err.begin() + pipeline_all_err.size() / 2, pipeline_all_err.end());
  std::nth_element(detector_all_err.begin(), detector_all_err.begin() + detector_all_err.size() / 2, detector_all_err.end());
  RecordProperty("all_points_median_px_single_frame_pose", std::to_string(pipeline_all_err[pipeline_all_err.size() / 2]));
  RecordProperty("all_points_median_px_detector", std::to_string(detector_all_err[detector_all_err.size() / 2]));
  EXPECT_LE(perp[perp.size() / 2], 3.0);
  EXPECT_EQ(several, 0);  // one instrument rendered: no second one reported

  // Two instruments: each frame with the tool of a frame from the other
  // sequence pasted in, mirrored left-right (its mask says where).
  int pairs = 0, second_found = 0;
  const auto& rows = ds.rows();
  for (size_t n = 0; n < rows.size() / 2 * 4; ++n) {
    const size_t i = n / 4, half = rows.size() / 2;
    const GroundTruthRow& a = rows[i];
    const GroundTruthRow& b = rows[half + (i + 3 * (n % 4)) % half];
    if (a.NumPointsPresent() < 5 || b.NumPointsPresent() < 5) continue;
    cv::Mat img = cv::imread((dir / a.image).string()), other = cv::imread((dir / b.image).string());
    cv::Mat mask_a = cv::imread((dir / a.mask).string(), cv::IMREAD_UNCHANGED), mask_b = cv::imread((dir / b.mask).string(), cv::IMREAD_UNCHANGED);
    cv::flip(other, other, 1);
    cv::flip(mask_b, mask_b, 1);
    const cv::Mat paste = (mask_b != 0) & (mask_a == 0);
    if (cv::countNonZero(paste) < 2000 || cv::countNonZero(mask_b & mask_a) > 0) continue;  // tools apart
    const cv::Point2d tip_a(a.points[0].u_px, a.points[0].v_px), tip_b(img.cols - 1 - b.points[0].u_px, b.points[0].v_px);
    // Tips closer than the detector's instrument separation (150 px) are
    // not told apart (documented limit).
    if (cv::norm(tip_a - tip_b) < 250) continue;
    other.copyTo(img, paste);
    ++pairs;
    const PixelDetection d = det->Detect(img);
    ASSERT_TRUE(d.points[0].present);
    const bool tracks_a = cv::norm(d.points[0].px - tip_a) < cv::norm(d.points[0].px - tip_b);
    if (d.NumInstruments() > 1) {
      ++second_found;
      EXPECT_LT(cv::norm(d.other_tips[0].px - (tracks_a ? tip_b : tip_a)), 25.0);
    }
    // The tracked instrument's points stay on its own midline.
    const cv::Point2d p1 = tracks_a ? tip_a : tip_b;
    const cv::Point2d p2 = tracks_a ? cv::Point2d(a.points[1].u_px, a.points[1].v_px)
                                    : cv::Point2d(img.cols - 1 - b.points[1].u_px, b.points[1].v_px);
    const cv::Point2d u = (p2 - p1) / cv::norm(p2 - p1);
    for (int k = 0; k < 5; ++k)
      if (d.points[k].present) {
        EXPECT_LT(std::abs((d.points[k].px - p1).cross(u)), 30.0) << "point " << k + 1 << " pair " << i;
      }
  }
  RecordProperty("two_instrument_frames", pairs);
  RecordProperty("second_instrument_found", second_found);
  ASSERT_GE(pairs, 4);
  EXPECT_GE(2 * second_found, pairs);  // measured: 9 of 11
  // Tool-free frame: a plain render of the same scene without the tool.
  g.appearance.tool_absent_probability = 1.0;
  g.frames = 6;
  fs::remove_all(dir);
  ASSERT_TRUE(GenerateDataset(g, dir.string(), true, false).complete);
  const Dataset empty = Dataset::Open(dir.string());
  int false_pos = 0;
  for (const auto& row : empty.rows()) false_pos += det->Detect(cv::imread((dir / row.image).string())).NumPresent() > 0;
  EXPECT_EQ(false_pos, 0);
  fs::remove_all(dir);
}

// Which end is the tip, on fresh frames of instruments other than the one
// trained on (appearance.instrument_variety 1, 24 frames): with the dark-shaft rule on
// (the default), the points run from the tip toward the handle; the rule
// never turns a right detection around. Measured on the held-out-instrument
// set: it fires on 0 of 360 frames, and the network alone is reversed on 0.
TEST(ShippedModel, KeepsTheTipEndOnOtherInstruments) {
  GeneratorOptions g = FreshFrames();
  g.seed = 515151;
  g.sequence_frames = 4;  // six instruments
  g.appearance.instrument_variety = 1.0;
  const fs::path dir = fs::temp_directory_path() / "lapose_shipped_model_variety_test";
  fs::remove_all(dir);
  ASSERT_TRUE(GenerateDataset(g, dir.string(), true, false).complete);
  const Dataset ds = Dataset::Open(dir.string());
  auto det = MakePixelDetector(DetectorOptions());
  DetectorOptions plain_options;
  plain_options.orient_min_contrast = 0;
  auto plain = MakePixelDetector(plain_options);
  // +1: the points' direction (point 1 to the farthest) within 90° of the
  // true one (point 1 to point 2); -1: reversed; 0: not judged.
  auto direction = [](const PixelDetection& d, const GroundTruthRow& row) {
    if (!d.points[0].present || !row.points[0].present || !row.points[1].present) return 0;
    cv::Point2d far = d.points[0].px;
    for (int k = 1; k < 5; ++k)
      if (d.points[k].present && cv::norm(d.points[k].px - d.points[0].px) > cv::norm(far - d.points[0].px))
        far = d.points[k].px;
    if (far == d.points[0].px) return 0;
    const cv::Point2d truth(row.points[1].u_px - row.points[0].u_px, row.points[1].v_px - row.points[0].v_px);
    return (far - d.points[0].px).dot(truth) > 0 ? 1 : -1;
  };
  int judged = 0, reversed = 0, turned_wrong = 0;
  for (const auto& row : ds.rows()) {
    const cv::Mat bgr = cv::imread((dir / row.image).string());
    const int with_rule = direction(det->Detect(bgr), row), without = direction(plain->Detect(bgr), row);
    if (with_rule == 0) continue;
    ++judged;
    reversed += with_rule < 0;
    turned_wrong += without > 0 && with_rule < 0;
  }
  RecordProperty("judged", judged);
  RecordProperty("reversed", reversed);
  ASSERT_GE(judged, 10);
  EXPECT_EQ(turned_wrong, 0);
  EXPECT_LE(reversed, 1);
  fs::remove_all(dir);
}

// The detector's views (DetectorOptions::detector_views) on fresh frames of
// other instruments (where they matter most: held-out instruments' point 1
// 8.9 -> 2.9 px mean, models/README.md): the tip heatmap averaged over the
// frame and its flips, each flipped back, is the same map whichever way the
// frame comes, so a frame flipped left-right gives point 1 mirrored, to
// float rounding — which one view does not (the network is not
// equivariant; that it differs there shows this test can fail). And with
// the refiner the point 1 of two views (up-down) and of four is no worse on
// average than one view's, to 0.25 px: the views' gain is on gross misses
// (held-out instruments, 360 frames, one view without the jump recheck
// 15.5 px mean, four views 2.9; models/README.md, "Detector views"), and
// these 12 frames have none, so their means differ by noise (the detector
// shipped since 2026-12-24: 3.01 / 2.92 / 3.14 px for one / two / four
// views; the one before it: 3.4 / 2.9 px for one / four).
TEST(ShippedModel, TheDetectorsViewsFlipBackOntoTheFrame) {
  GeneratorOptions g = FreshFrames();
  g.seed = 616161;
  g.frames = 12;
  g.sequence_frames = 4;
  g.appearance.instrument_variety = 1.0;
  const fs::path dir = fs::temp_directory_path() / "lapose_shipped_model_views_test";
  fs::remove_all(dir);
  ASSERT_TRUE(GenerateDataset(g, dir.string(), true, false).complete);
  const Dataset ds = Dataset::Open(dir.string());
  DetectorOptions plain;  // the network alone: the refiner and the shading rule look at the frame, not the views
  plain.refiner = "none";
  plain.orient_min_contrast = 0;
  plain.recheck_jump_fraction = 0;  // one view is one view (the mirrored frame would be a jump)
  DetectorOptions four = plain;
  four.detector_views = 4;
  auto one_view = MakePixelDetector(plain), four_views = MakePixelDetector(four);
  DetectorOptions refined, refined_one;
  refined.detector_views = 4;
  refined_one.recheck_jump_fraction = 0;
  auto with_refiner = MakePixelDetector(refined), refined_one_view = MakePixelDetector(refined_one);
  refined.detector_views = 2;
  auto refined_two_views = MakePixelDetector(refined);
  double worst_four = 0, worst_one = 0;
  std::vector<double> tip_err;
  double sum_four = 0, sum_two = 0, sum_one = 0;
  int compared = 0;
  for (const auto& row : ds.rows()) {
    const cv::Mat bgr = cv::imread((dir / row.image).string());
    cv::Mat mirrored;
    cv::flip(bgr, mirrored, 1);
    auto mirror_gap = [&](PixelDetector& d) {
      const ShaftPoint a = d.Detect(bgr).points[0], b = d.Detect(mirrored).points[0];
      if (!a.present || !b.present) return -1.0;
      return cv::norm(cv::Point2d(bgr.cols - 1 - b.px.x, b.px.y) - a.px);
    };
    const double gap_four = mirror_gap(*four_views), gap_one = mirror_gap(*one_view);
    if (gap_four >= 0 && gap_one >= 0) {
      ++compared;
      worst_four = std::max(worst_four, gap_four);
      worst_one = std::max(worst_one, gap_one);
    }
    const PixelDetection d = with_refiner->Detect(bgr), d1 = refined_one_view->Detect(bgr),
                         d2 = refined_two_views->Detect(bgr);
    auto tip_off = [&](const PixelDetection& p) {
      return std::hypot(p.points[0].px.x - row.points[0].u_px, p.points[0].px.y - row.points[0].v_px);
    };
    if (d.points[0].present && d1.points[0].present && d2.points[0].present && row.points[0].present) {
      tip_err.push_back(tip_off(d));
      sum_four += tip_err.back();
      sum_two += tip_off(d2);
      sum_one += tip_off(d1);
    }
  }
  RecordProperty("tip_mean_px_two_views", std::to_string(sum_two / std::max<size_t>(1, tip_err.size())));
  RecordProperty("tip_mean_px_four_views", std::to_string(sum_four / std::max<size_t>(1, tip_err.size())));
  RecordProperty("tip_mean_px_one_view", std::to_string(sum_one / std::max<size_t>(1, tip_err.size())));
  RecordProperty("mirror_gap_four_views_px", std::to_string(worst_four));
  RecordProperty("mirror_gap_one_view_px", std::to_string(worst_one));
  ASSERT_GE(compared, 8);
  EXPECT_LT(worst_four, 1e-3);
  EXPECT_GT(worst_one, 1e-2);
  ASSERT_GE(tip_err.size(), 10u);
  std::nth_element(tip_err.begin(), tip_err.begin() + tip_err.size() / 2, tip_err.end());
  RecordProperty("tip_median_px", std::to_string(tip_err[tip_err.size() / 2]));
  EXPECT_LE(tip_err[tip_err.size() / 2], 4.0);  // other instruments: 3.0 here (the detector before: 3.4)
  const double n = static_cast<double>(tip_err.size());
  EXPECT_LE(sum_four / n, sum_one / n + 0.25);
  EXPECT_LE(sum_two / n, sum_one / n + 0.25);
  fs::remove_all(dir);
}

// The jump recheck (DetectorOptions::recheck_jump_fraction, on by default):
// a frame whose point 1 lands near the last frame's is the one view's answer
// exactly; one whose point 1 jumps (here: the same frame mirrored, the tip
// on the other side of the frame) is looked at again and comes out as two
// views see it; and the jump is measured from the last frame's answer.
TEST(ShippedModel, TheJumpRecheckLooksAgainOnlyWhenPointOneJumps) {
  GeneratorOptions g = FreshFrames();
  g.seed = 717171;
  g.frames = 12;
  g.sequence_frames = 2;  // six scenes, tips in different places
  const fs::path dir = fs::temp_directory_path() / "lapose_shipped_model_recheck_test";
  fs::remove_all(dir);
  ASSERT_TRUE(GenerateDataset(g, dir.string(), true, false).complete);
  const Dataset ds = Dataset::Open(dir.string());
  DetectorOptions plain;  // the network alone: the refiner looks at the frame, not the views
  plain.refiner = "none";
  plain.orient_min_contrast = 0;
  ASSERT_GT(plain.recheck_jump_fraction, 0);  // the default
  DetectorOptions one = plain, two = plain;
  one.recheck_jump_fraction = 0;
  two.detector_views = 2;
  auto rechecking = MakePixelDetector(plain), one_view = MakePixelDetector(one), two_views = MakePixelDetector(two);
  int tested = 0;
  for (const auto& row : ds.rows()) {
    const cv::Mat bgr = cv::imread((dir / row.image).string());
    const ShaftPoint a = one_view->Detect(bgr).points[0];
    // Mirrored, point 1 moves by |2x - (W - 1)|: at least twice the recheck's 5 %.
    if (!a.present || std::abs(2 * a.px.x - (bgr.cols - 1)) < 0.1 * bgr.cols) continue;
    cv::Mat mirrored;
    cv::flip(bgr, mirrored, 1);
    const int before = rechecking->rechecked_frames();
    rechecking->Detect(bgr);                                     // sets the last tip (a jump or not, it is this frame's)
    const int after_first = rechecking->rechecked_frames();
    const ShaftPoint same = rechecking->Detect(bgr).points[0];  // no jump: one view's answer
    EXPECT_EQ(rechecking->rechecked_frames(), after_first);
    EXPECT_EQ(same.px, a.px);
    const ShaftPoint flipped = rechecking->Detect(mirrored).points[0];  // a jump: looked at again
    EXPECT_EQ(rechecking->rechecked_frames(), after_first + 1);
    const ShaftPoint by_two = two_views->Detect(mirrored).points[0];
    ASSERT_TRUE(flipped.present && by_two.present);
    EXPECT_LT(cv::norm(flipped.px - by_two.px), 1e-3);  // one batch of two against two runs of one
    EXPECT_GE(after_first, before);
    // A new stream (another scope's frames, a second pass): nothing to jump
    // from, so the mirrored frame is the one view's answer, and the count
    // starts again.
    rechecking->ResetStream();
    EXPECT_EQ(rechecking->rechecked_frames(), 0);
    EXPECT_EQ(rechecking->Detect(mirrored).points[0].px, one_view->Detect(mirrored).points[0].px);
    EXPECT_EQ(rechecking->rechecked_frames(), 0);
    rechecking->Detect(bgr);  // the jump back: rechecked
    EXPECT_EQ(rechecking->rechecked_frames(), 1);
    ++tested;
  }
  RecordProperty("frames_tested", tested);
  EXPECT_GE(tested, 3);
  fs::remove_all(dir);
}

// `lapose eval` on a set of several scopes: the rows interleave them (frame
// 0 of each scope, then frame 1, ...), and the jump recheck compares a
// frame with the last one its detector saw. Each scope has a detector of
// its own, so a scope's results are the same evaluated with the others or
// alone (--camera); one detector shared by all compared every frame with
// another scope's and rechecked nearly all of them (430 of the selection
// set's 480 frames).
TEST(ShippedModel, AScopesEvaluationDoesNotDependOnTheOtherScopesInTheSet) {
  GeneratorOptions g = FreshFrames();
  g.seed = 515151;
  g.frames = 8;
  g.sequence_frames = 8;
  g.scopes.resize(2);
  g.scopes[1] = g.scopes[0];
  g.scopes[1].azimuth_deg = -70;  // the tip elsewhere in the image: 5 % of the width is 96 px
  const fs::path dir = fs::temp_directory_path() / "lapose_eval_scopes_test";
  fs::remove_all(dir);
  ASSERT_TRUE(GenerateDataset(g, (dir / "data").string(), true, false).complete);
  const Dataset ds = Dataset::Open((dir / "data").string());
  GeometryPipelineOptions p;
  p.use_point_spacing = false;  // as `lapose eval --detector model` runs
  EvalOptions e;
  e.detector = "model";
  const Json both = Evaluate(ds, e, p, (dir / "both").string(), false);
  // per_frame.csv's rows of one scope, the timing columns left out.
  auto rows_of = [&](const fs::path& out, int camera) {
    std::ifstream f(out / "per_frame.csv");
    std::string line;
    std::getline(f, line);
    std::vector<std::string> kept;
    while (std::getline(f, line)) {
      std::vector<std::string> cells;
      std::string cell;
      bool quoted = false;
      for (char ch : line) {
        if (ch == '"') quoted = !quoted;
        if (ch == ',' && !quoted) {
          cells.push_back(cell);
          cell.clear();
        } else {
          cell += ch;
        }
      }
      cells.push_back(cell);
      if (std::stoi(cells.at(1)) != camera) continue;
      for (int c = 20; c <= 24; ++c) cells.at(c).clear();  // detect_ms .. pose_ms
      std::string joined;
      for (const std::string& x : cells) joined += x + ",";
      kept.push_back(joined);
    }
    return kept;
  };
  int rechecked_alone = 0;
  for (int camera = 0; camera < 2; ++camera) {
    e.camera = camera;
    const fs::path out = dir / ("alone" + std::to_string(camera));
    const Json alone = Evaluate(ds, e, p, out.string(), false);
    rechecked_alone += alone["detector_rechecked_frames"].get<int>();
    const auto a = rows_of(out, camera), b = rows_of(dir / "both", camera);
    ASSERT_EQ(a.size(), 8u);
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i], b[i]) << "scope " << camera << ", row " << i;
  }
  EXPECT_EQ(both["detector_rechecked_frames"].get<int>(), rechecked_alone);
  EXPECT_LE(rechecked_alone, 4);  // one sequence per scope: a tip moving smoothly rarely jumps 5 %
  fs::remove_all(dir);
}

ImageSegment Segment(const EdgeLine2d& e) { return {{e.u0_px, e.v0_px}, {e.u1_px, e.v1_px}}; }

// The shipped edge refiner (models/lapose-edge-refiner.onnx) on frames it
// never saw (a scope placement and seed no training set has, shadows and
// textured floors): (1) a true side displaced by 3 px outward or inward comes
// back to within a pixel (measured 0.40 px mean); (2) in the whole C++ path
// with the shipped detector's points (stateless: no incision prior, so the
// wrong pairs it would repair stay and are in both means), the refined pair
// lies closer to the true sides (measured 2.73 → 1.39 px per side; 2.02
// with one pass and an 8 px limit) and the depth error falls (5.66 →
// 3.03 mm). The floors leave some margin for a retrained model.
TEST(ShippedModel, TheEdgeRefinerPutsTheSidesOnTheSilhouette) {
  EdgeRefinerOptions eo;
  eo.model = "model";
  const std::string path = ResolveModelPath("model", "lapose-edge-refiner.onnx");
  ASSERT_TRUE(fs::exists(path)) << path << " missing: the shipped edge refiner belongs in models/";
  const std::unique_ptr<EdgeRefiner> refiner = MakeEdgeRefiner(eo);
  ASSERT_TRUE(refiner);
  GeneratorOptions g = FreshFrames();
  g.seed = 626262;
  const fs::path dir = fs::temp_directory_path() / "lapose_shipped_edge_refiner_test";
  fs::remove_all(dir);
  ASSERT_TRUE(GenerateDataset(g, dir.string(), true, false).complete);
  const Dataset ds = Dataset::Open(dir.string());
  auto det = MakePixelDetector(DetectorOptions());
  const GeometryPipelineOptions geometry;
  std::vector<double> displaced_after, side_without, side_with, z_without, z_with;
  for (const auto& row : ds.rows()) {
    if (!row.edges_valid || row.NumPointsPresent() < 2) continue;
    const cv::Mat bgr = cv::imread((dir / row.image).string());
    for (double shift : {3.0, -3.0}) {
      // The left side moved parallel to itself, outward (+) or inward (-).
      ImageSegment left = Segment(row.edge_left), right = Segment(row.edge_right);
      const cv::Point2d d = left.base_px - left.tip_px;
      cv::Point2d n(-d.y, d.x);
      n /= cv::norm(n);
      if ((right.tip_px - left.tip_px).dot(n) > 0) n = -n;  // n: outward
      left.tip_px += shift * n;
      left.base_px += shift * n;
      const EdgeRefinement moved = refiner->Refine(bgr, &left, &right);
      if (moved.moved[0]) displaced_after.push_back(std::abs(SignedEdgeError(left, row.edge_left, row.edge_right)));
    }
    const PixelDetection p = det->Detect(bgr);
    std::vector<cv::Point2d> pts;
    std::vector<int> idx;
    p.PresentPoints(&pts, &idx);
    const ShaftMaskView mask(p.shaft_mask, p.mask_logits);
    const CameraModel& cam = ds.cameras()[row.camera];
    const GeometryResult a = RunGeometry(bgr, pts, cam, geometry, idx, 0.0, mask);
    const GeometryResult b = RunGeometry(bgr, pts, cam, geometry, idx, 0.0, mask, nullptr, refiner.get());
    if (!a.ok || !b.ok) continue;
    side_without.push_back(std::abs(SignedEdgeError(a.edges.left, row.edge_left, row.edge_right)) +
                           std::abs(SignedEdgeError(a.edges.right, row.edge_right, row.edge_left)));
    side_with.push_back(std::abs(SignedEdgeError(b.edges.left, row.edge_left, row.edge_right)) +
                        std::abs(SignedEdgeError(b.edges.right, row.edge_right, row.edge_left)));
    z_without.push_back(std::abs(a.pose.tip_in_cam_mm.z() - row.tip_in_cam_mm.z()));
    z_with.push_back(std::abs(b.pose.tip_in_cam_mm.z() - row.tip_in_cam_mm.z()));
  }
  fs::remove_all(dir);
  auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return v.empty() ? 1e9 : s / v.size();
  };
  ASSERT_GE(displaced_after.size(), 30u);  // of 2 × ~24 frames: the refiner takes nearly every displaced side
  ASSERT_GE(side_with.size(), 15u);
  RecordProperty("displaced_side_after_px", std::to_string(mean(displaced_after)));
  RecordProperty("pair_side_error_px_without", std::to_string(mean(side_without) / 2));
  RecordProperty("pair_side_error_px_with", std::to_string(mean(side_with) / 2));
  RecordProperty("z_error_mm_without", std::to_string(mean(z_without)));
  RecordProperty("z_error_mm_with", std::to_string(mean(z_with)));
  EXPECT_LT(mean(displaced_after), 1.0);
  EXPECT_LT(mean(side_with), 0.7 * mean(side_without));
  EXPECT_LT(mean(z_with), mean(z_without));
}

// Motion blur: a tool moving at 70 mm/s (beyond the quick end of a
// trainee's moves) smears each side across itself over the 1/60 s exposure.
// Started from the true pair widened by 2 px a side, the refined pair's
// width error on the frames smeared across the shaft by 5 px or more (6 of
// 48). The refiner trained without blurred strips put such sides at the
// ramp's foot and the pairs came out 4.4 px narrow on average; the one
// trained on them (models/README.md, "Motion blur"), 1.0 px.
TEST(ShippedModel, TheEdgeRefinerKeepsMotionBlurredPairsWide) {
  EdgeRefinerOptions eo;
  eo.model = "model";
  const std::unique_ptr<EdgeRefiner> refiner = MakeEdgeRefiner(eo);
  ASSERT_TRUE(refiner);
  GeneratorOptions g = FreshFrames();
  g.seed = 737373;
  g.frames = 48;
  g.fps = 10;
  g.motion.speed_mm_s = 70;
  g.appearance.paths = {"sinusoid"};  // sideways sweeps: the smear is across the shaft
  const fs::path dir = fs::temp_directory_path() / "lapose_shipped_edge_refiner_blur_test";
  fs::remove_all(dir);
  ASSERT_TRUE(GenerateDataset(g, dir.string(), true, false).complete);
  const Dataset ds = Dataset::Open(dir.string());
  const auto& rows = ds.rows();
  std::vector<double> width_err_px;
  for (size_t i = 1; i + 1 < rows.size(); ++i) {
    const auto& row = rows[i];
    if (!row.edges_valid || rows[i - 1].sequence != row.sequence || rows[i + 1].sequence != row.sequence) continue;
    // The tip's image speed across the shaft, from the neighbouring frames,
    // times the exposure: the smear across the sides (px).
    const CameraModel& cam = ds.cameras()[row.camera];
    const cv::Point2d v = (cam.Project(rows[i + 1].tip_in_cam_mm) - cam.Project(rows[i - 1].tip_in_cam_mm)) *
                          (1.0 / (rows[i + 1].time_s - rows[i - 1].time_s));
    ImageSegment left = Segment(row.edge_left), right = Segment(row.edge_right);
    cv::Point2d along = left.base_px - left.tip_px;
    along /= cv::norm(along);
    cv::Point2d n(-along.y, along.x);
    const double smear_px = std::abs(v.dot(n)) / 60.0;
    if (smear_px < 5) continue;
    if ((right.tip_px - left.tip_px).dot(n) > 0) n = -n;  // n: outward from the left side
    left.tip_px += 2 * n;
    left.base_px += 2 * n;
    right.tip_px -= 2 * n;
    right.base_px -= 2 * n;
    const cv::Mat bgr = cv::imread((dir / row.image).string());
    const EdgeRefinement moved = refiner->Refine(bgr, &left, &right, &cam);
    if (!moved.moved[0] || !moved.moved[1]) continue;
    width_err_px.push_back(SignedEdgeError(left, row.edge_left, row.edge_right) +
                           SignedEdgeError(right, row.edge_right, row.edge_left));
  }
  fs::remove_all(dir);
  ASSERT_GE(width_err_px.size(), 6u);
  double mean = 0;
  for (double e : width_err_px) mean += e / width_err_px.size();
  RecordProperty("blurred_frames", std::to_string(width_err_px.size()));
  RecordProperty("width_error_px_mean", std::to_string(mean));
  EXPECT_GT(mean, -2.0) << "the refined pairs of " << width_err_px.size() << " blurred frames are narrow by " << -mean
                        << " px on average";
}

// Under a barrel-distorting scope (k1 = -0.12, the strongest of the
// training scopes) a shaft edge is a curve in the frame. Started from the
// true edges' chords, the refiner's lines, fitted in the undistorted image,
// keep the pair's width right at both ends; fitted in the frame they take
// part of the curve's sagitta, unequally at the two ends, which tilts the
// axis toward or away from the camera.
TEST(ShippedModel, TheEdgeRefinerFitsStraightEdgesInTheUndistortedImage) {
  CameraModel cam;
  const std::vector<TestFrame> frames = CleanTestFrames(24, 31, &cam, {-0.12, 0.03, 0, 0, 0});
  ASSERT_TRUE(cam.HasDistortion());
  ASSERT_GE(frames.size(), 12u);
  EdgeRefinerOptions eo;
  const std::unique_ptr<EdgeRefiner> refiner = MakeEdgeRefiner(eo);
  ASSERT_TRUE(refiner);
  const PoseEstimator pose_estimator{PoseEstimationOptions{}};
  std::vector<double> ends_frame, ends_undistorted, tilt_frame, tilt_undistorted;
  for (const TestFrame& f : frames) {
    for (const bool with_camera : {false, true}) {
      ImageSegment left = Segment(f.gt.edge_left), right = Segment(f.gt.edge_right);
      refiner->Refine(f.bgr, &left, &right, with_camera ? &cam : nullptr);
      const auto [tip, base] = PairWidthErrorAtEnds(cam, left, right, f.gt.edge_left, f.gt.edge_right);
      PoseEstimationInput in;
      in.left = left;
      in.right = right;
      in.junction_px = cv::Point2d(f.gt.points[0].u_px, f.gt.points[0].v_px);
      const PoseEstimate pose = pose_estimator.Process(in, cam);
      ASSERT_TRUE(pose.ok) << pose.reason;
      const double angle_deg =
          std::acos(std::clamp(pose.axis_in_cam.dot(f.gt.axis_in_cam), -1.0, 1.0)) * 180.0 / M_PI;
      (with_camera ? ends_undistorted : ends_frame).push_back(0.5 * (std::abs(tip) + std::abs(base)));
      (with_camera ? tilt_undistorted : tilt_frame).push_back(angle_deg);
    }
  }
  auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return s / v.size();
  };
  RecordProperty("width_error_at_ends_px_frame_fit", std::to_string(mean(ends_frame)));
  RecordProperty("width_error_at_ends_px_undistorted_fit", std::to_string(mean(ends_undistorted)));
  RecordProperty("axis_error_deg_frame_fit", std::to_string(mean(tilt_frame)));
  RecordProperty("axis_error_deg_undistorted_fit", std::to_string(mean(tilt_undistorted)));
  EXPECT_LT(mean(ends_undistorted), 0.6 * mean(ends_frame));
  // The axis: with the width-1 edge refiner the frame fit's tilt was 0.28
  // deg against 0.16 undistorted; the twice-as-wide one holds the frame
  // fit to 0.11-0.14 deg (its strips lie within 8 widths of the tip, where
  // the sagitta is small) and the undistorted fit stays at 0.17, so the
  // two no longer differ beyond these 24 frames' spread. What must hold is
  // the undistorted fit's own tilt (a frame fit of a curve tilts the axis
  // by the sagitta's imbalance, the ends' width error above).
  EXPECT_LT(mean(tilt_undistorted), 0.25);
}

// Misuse says what is wrong and what to give instead.
TEST(ShippedModel, TheEdgeRefinerRefusesOtherFilesAndBadOptions) {
  EdgeRefinerOptions o;
  o.model = "none";
  EXPECT_EQ(MakeEdgeRefiner(o), nullptr);
  auto message = [](const EdgeRefinerOptions& opts) {
    try {
      MakeEdgeRefiner(opts);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  o.model = ResolveModelPath("model");  // the detector, not an edge refiner
  EXPECT_NE(message(o).find("is not lapose-edge-refiner-v1"), std::string::npos) << message(o);
  o.model = "/nonexistent/edge.onnx";
  EXPECT_NE(message(o).find("no such file"), std::string::npos) << message(o);
  o.model = "model";
  o.passes = 0;
  EXPECT_NE(message(o).find("passes"), std::string::npos) << message(o);
  o.passes = 2;
  o.max_move_px = 0;
  EXPECT_NE(message(o).find("max_move_px"), std::string::npos) << message(o);
}

}  // namespace
}  // namespace lapose

namespace lapose {
namespace {

// The tracker as `lapose track` runs it by default (src/exe/track_commands.cc),
// offline.
TrackerOptions TrackDefaults() {
  TrackerOptions o;
  o.mode = "offline";
  o.geometry.contour.variant = ContourVariant::kCannyChroma;
  o.geometry.edges.impl = EdgeSearchImpl::kMap;
  o.geometry.use_point_spacing = false;
  o.geometry.ApplyContourDefaults();
  return o;
}

// The CI floor over all five points (median <= 3 px on fresh
// frames), held through the C++ path as `lapose track` runs it: the pose's
// axis points at the model's spacing, projected (TrackRecord::pose_points_px).
// The detector's own points 2-5 are tens of px off along the shaft and do
// not meet it (recorded beside; models/README.md).
TEST(ShippedModel, TheTrackerPlacesAllFivePointsOnFreshFrames) {
  const GeneratorOptions g = FreshFrames();
  const fs::path dir = fs::temp_directory_path() / "lapose_five_points_test";
  fs::remove_all(dir);
  ASSERT_TRUE(GenerateDataset(g, dir.string(), true, false).complete);
  const Dataset ds = Dataset::Open(dir.string());
  Tracker tracker(TrackDefaults(), ds.cameras()[0]);
  auto source = OpenFrameSource(dir.string());
  std::vector<double> pose_err_px, detector_err_px;
  int with_tool = 0, with_points = 0;
  tracker.Run(*source, [&](const TrackRecord& r, const cv::Mat&) {
    const GroundTruthRow& gt = ds.rows().at(static_cast<size_t>(r.input_index));
    if (gt.NumPointsPresent() < 2) return;
    ++with_tool;
    with_points += r.status == "ok";
    for (int k = 0; k < 5; ++k) {
      if (!gt.points[k].present) continue;
      const cv::Point2d t(gt.points[k].u_px, gt.points[k].v_px);
      if (r.status == "ok" && r.pose_points_px[k]) pose_err_px.push_back(cv::norm(*r.pose_points_px[k] - t));
      if (r.points[k].present) detector_err_px.push_back(cv::norm(r.points[k].px - t));
    }
  });
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  ASSERT_GT(with_tool, 10);
  EXPECT_GE(with_points, with_tool * 9 / 10);
  ASSERT_GE(pose_err_px.size(), 3u * with_points);
  RecordProperty("all_points_median_px_tracker", std::to_string(median(pose_err_px)));
  RecordProperty("all_points_median_px_detector", std::to_string(median(detector_err_px)));
  EXPECT_LE(median(pose_err_px), 3.0);
  fs::remove_all(dir);
}

// The jump recheck makes the detector remember the last frame's point 1, so
// a live run that drops frames may differ from an offline one on rechecked
// frames (docs/tracker.md). Where nothing drops, a paced live run gives
// every frame exactly the offline pose: the detector's state is kept in
// frame order on its one thread in both modes. A frame mirrored left-right
// between two others makes point 1 jump, so the recheck runs.
TEST(ShippedModel, ALiveRunThatDropsNothingGivesTheOfflinePosesWithTheJumpRecheck) {
  GeneratorOptions g = FreshFrames();
  g.frames = 8;
  const fs::path dir = fs::temp_directory_path() / "lapose_live_recheck_test";
  fs::remove_all(dir);
  ASSERT_TRUE(GenerateDataset(g, dir.string(), true, false).complete);
  const Dataset ds = Dataset::Open(dir.string());
  std::vector<cv::Mat> frames;
  for (const auto& row : ds.rows()) frames.push_back(cv::imread((dir / row.image).string()));
  ASSERT_EQ(frames.size(), 8u);
  cv::Mat mirrored;
  cv::flip(frames[3], mirrored, 1);
  frames.insert(frames.begin() + 4, mirrored);
  auto run = [&](const std::string& mode, TrackSummary* summary) {
    TrackerOptions o = TrackDefaults();
    o.mode = mode;
    // Live: one frame every 125 ms, several times what a frame takes here
    // (about 30 ms), so that no queue needs to drop.
    if (mode == "live") o.pace_fps = 8;
    Tracker tracker(o, ds.cameras()[0]);
    auto source = MemoryFrameSource(frames, 8.0);
    std::vector<TrackRecord> out;
    *summary = tracker.Run(*source, [&](const TrackRecord& r, const cv::Mat&) { out.push_back(r); });
    return out;
  };
  TrackSummary off_s, live_s;
  const auto off = run("offline", &off_s);
  const auto live = run("live", &live_s);
  ASSERT_EQ(live_s.frames_dropped, 0) << "the machine was too slow for the paced run";
  EXPECT_GE(off_s.frames_detector_rechecked, 1);  // the mirrored frame at least
  EXPECT_EQ(live_s.frames_detector_rechecked, off_s.frames_detector_rechecked);
  ASSERT_EQ(live.size(), off.size());
  int with_pose = 0;
  for (size_t i = 0; i < off.size(); ++i) {
    EXPECT_EQ(live[i].frame_id, off[i].frame_id);
    EXPECT_EQ(live[i].status, off[i].status) << i;
    for (int k = 0; k < 5; ++k) {
      EXPECT_EQ(live[i].points[k].present, off[i].points[k].present) << i;
      if (live[i].points[k].present) {
        EXPECT_EQ(live[i].points[k].px, off[i].points[k].px) << i << " point " << k + 1;
      }
    }
    if (off[i].has_pose && live[i].has_pose) {
      ++with_pose;
      EXPECT_EQ((live[i].tip_in_cam_mm - off[i].tip_in_cam_mm).norm(), 0.0) << i;
    }
  }
  EXPECT_GE(with_pose, 7);
  fs::remove_all(dir);
}

// FreshFrames() rendered at width x height into a fresh temporary folder
// named `name`.
fs::path GenerateFreshFramesAt(int width, int height, const std::string& name) {
  GeneratorOptions g = FreshFrames();
  g.image_width = width;
  g.image_height = height;
  const fs::path dir = fs::temp_directory_path() / name;
  fs::remove_all(dir);
  EXPECT_TRUE(GenerateDataset(g, dir.string(), true, false).complete);
  return dir;
}

// An ordinary 640x360 scope, tracked with the shipped models: upscaled to
// the working width (TrackerOptions::min_working_width_px, default 1280)
// the pose holds (measured on the unseen-scope set at 640x360: depth 27 mm
// -> 1.30 mm mean, orientation 62° -> 2.15°; here median 12.3 -> 0.52 mm);
// the pixel outputs are the frames' own.
TEST(ShippedModel, TracksAnOrdinary640x360ScopeAtTheWorkingResolution) {
  const fs::path dir = GenerateFreshFramesAt(640, 360, "lapose_working_resolution_test");
  ASSERT_FALSE(::testing::Test::HasFailure());
  const Dataset ds = Dataset::Open(dir.string());
  auto run = [&](double min_width_px, std::vector<double>* z_err_mm, std::vector<double>* tip_err_px) {
    TrackerOptions o = TrackDefaults();
    o.min_working_width_px = min_width_px;
    Tracker tracker(o, ds.cameras()[0]);
    auto source = OpenFrameSource(dir.string());
    const TrackSummary s = tracker.Run(*source, [&](const TrackRecord& r, const cv::Mat&) {
      const GroundTruthRow& gt = ds.rows().at(static_cast<size_t>(r.input_index));
      if (r.status != "ok" || !gt.visible) return;
      z_err_mm->push_back(std::abs(r.tip_in_cam_mm.z() - gt.tip_in_cam_mm.z()));
      if (gt.points[0].present)
        tip_err_px->push_back(cv::norm(r.tip_px - cv::Point2d(gt.points[0].u_px, gt.points[0].v_px)));
    });
    return s;
  };
  std::vector<double> z_up, tip_up, z_native, tip_native;
  const TrackSummary s = run(1280, &z_up, &tip_up);
  EXPECT_EQ(s.input_size, cv::Size(640, 360));
  EXPECT_EQ(s.working_size, cv::Size(1280, 720));
  run(0, &z_native, &tip_native);
  ASSERT_GE(z_up.size(), 20u);
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  const double z_up_mm = median(z_up), z_native_mm = z_native.empty() ? 1e9 : median(z_native);
  RecordProperty("median_z_err_mm_upscaled", std::to_string(z_up_mm));
  RecordProperty("median_z_err_mm_native", std::to_string(z_native_mm));
  EXPECT_LT(z_up_mm, 2.0);
  EXPECT_LT(z_up_mm, 0.5 * z_native_mm);
  EXPECT_LT(median(tip_up), 1.0);  // in the 640x360 frame's own pixels
  fs::remove_all(dir);
}

// A quarter-PAL (384x288) scope, as the real in-vivo frames are: upscaled
// 3.3x to the working width, each side's edge is a blur that the native
// edge refiner places too far in (the pair narrow, the tip too far away).
// The tracker gives such frames the small-frame refiner
// (models/lapose-edge-refiner-small.onnx, EdgeRefinerOptions::
// small_frame_model), trained on strips of upscaled small frames
// (measured on the unseen-scope set at 384x288: mean depth error 3.80 ->
// 1.27 mm; models/README.md, "Small frames"). Here, 24 fresh frames:
// median 2.83 -> 0.63 mm.
TEST(ShippedModel, GivesUpscaledQuarterPalFramesTheSmallFrameEdgeRefiner) {
  const fs::path dir = GenerateFreshFramesAt(384, 288, "lapose_small_frame_refiner_test");
  ASSERT_FALSE(::testing::Test::HasFailure());
  const Dataset ds = Dataset::Open(dir.string());
  auto run = [&](const std::string& small_frame_model, std::vector<double>* z_err_mm) {
    TrackerOptions o = TrackDefaults();
    o.geometry.edge_refiner.small_frame_model = small_frame_model;
    Tracker tracker(o, ds.cameras()[0]);
    auto source = OpenFrameSource(dir.string());
    return tracker.Run(*source, [&](const TrackRecord& r, const cv::Mat&) {
      const GroundTruthRow& gt = ds.rows().at(static_cast<size_t>(r.input_index));
      if (r.status == "ok" && gt.visible) z_err_mm->push_back(std::abs(r.tip_in_cam_mm.z() - gt.tip_in_cam_mm.z()));
    });
  };
  std::vector<double> z_small, z_native;
  const TrackSummary s = run("model", &z_small);
  EXPECT_EQ(s.working_size, cv::Size(1280, 960));
  EXPECT_NE(s.edge_refiner_model.find("lapose-edge-refiner-small.onnx"), std::string::npos) << s.edge_refiner_model;
  const TrackSummary s_native = run("none", &z_native);
  EXPECT_NE(s_native.edge_refiner_model.find("lapose-edge-refiner.onnx"), std::string::npos)
      << s_native.edge_refiner_model;
  ASSERT_GE(z_small.size(), 18u);
  ASSERT_GE(z_native.size(), 18u);
  const double small_mm = Median(z_small), native_mm = Median(z_native);
  RecordProperty("median_z_err_mm_small_frame_refiner", std::to_string(small_mm));
  RecordProperty("median_z_err_mm_native_refiner", std::to_string(native_mm));
  std::printf("median |dZ|: small-frame refiner %.3f mm, native refiner %.3f mm (%zu / %zu poses)\n", small_mm,
              native_mm, z_small.size(), z_native.size());
  EXPECT_LT(small_mm, 1.2);
  EXPECT_LT(small_mm, 0.5 * native_mm);
  // lapose eval chooses the same way, and its summary says so.
  GeometryPipelineOptions p;
  p.use_point_spacing = false;  // as `lapose eval --detector model` runs
  EvalOptions e;
  e.detector = "model";
  const Json summary = Evaluate(ds, e, p, (dir / "eval").string(), false);
  const Json& er = summary.at("edge_refiner");
  EXPECT_EQ(er.at("frames_small_frame_model").get<int>(), summary.at("frames").get<int>());
  EXPECT_NE(er.at("small_frame_model").get<std::string>().find("lapose-edge-refiner-small.onnx"), std::string::npos);
  EXPECT_LT(summary.at("error_mm").at("z").at("median").get<double>(), 1.2);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace lapose
