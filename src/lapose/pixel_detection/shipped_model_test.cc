// The shipped models (models/lapose-detector.onnx and the point-1 refiner
// models/lapose-refiner.onnx) against the floor that CI holds them to. Needs
// the committed models; see models/README.md.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "lapose/dataset/dataset.h"
#include "lapose/eval/evaluation.h"
#include "lapose/pixel_detection/pixel_detection.h"
#include "lapose/synth/generator.h"

namespace lapose {
namespace {
namespace fs = std::filesystem;

// The shipped model on frames it never saw: the floor CI holds it to —
// detection (>= 2 points) >= 95 %, the tip point's median error <= 2.5 px at
// 1080p with the refiner and better than without it (<= 6 px without; <= 3
// px once the C++ path's tip and pose modules have placed it: the estimated
// tip projected), every point within 3 px of the shaft's midline (median),
// and no points on tool-free frames. (The floor of
// a 3 px median over all five points is not met yet: points 2-5 are placed
// on the midline but not at their true distances along it; models/README.md.)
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
  std::vector<double> err, err_unrefined, perp, pipeline_err;
  const GeometryPipelineOptions geometry;  // the defaults, as the tracker runs them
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
      if (r.ok) {
        const cv::Point2d q = ds.cameras()[row.camera].Project(r.pose.tip_in_cam_mm);
        pipeline_err.push_back(std::hypot(q.x - row.points[0].u_px, q.y - row.points[0].v_px));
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

}  // namespace
}  // namespace lapose
