#include "lapose/pixel_detection/pixel_detection.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/imgproc.hpp>

#include "lapose/util/error.h"

namespace lapose {
namespace {
namespace fs = std::filesystem;

// A logit map whose softmax is a sampled Gaussian around a sub-cell point
// (logits quadratic in the distance): the shape for which the soft-argmax is
// unbiased, and the one the training loss drives the network toward.
cv::Mat Bump(cv::Size size, cv::Point2d centre, double peak_logit, double sigma) {
  cv::Mat m(size, CV_32F);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      const double d2 = (x - centre.x) * (x - centre.x) + (y - centre.y) * (y - centre.y);
      m.at<float>(y, x) = static_cast<float>(std::max(-12.0, peak_logit - d2 / (2 * sigma * sigma)));
    }
  return m;
}

TEST(DecodeHeatmap, RecoversSubCellPositionsOfASymmetricPeak) {
  for (double fx : {0.0, 0.2, 0.5, 0.73}) {
    const cv::Point2d c(40 + fx, 20 - fx / 2);
    const ShaftPoint p = DecodeHeatmap(Bump({96, 56}, c, 3.0, 0.8), 2, 0.3);
    ASSERT_TRUE(p.present);
    // A 5x5 soft-argmax of a symmetric bump is unbiased up to the window
    // truncation: well under a tenth of a cell.
    EXPECT_NEAR(p.px.x, c.x, 0.08) << fx;
    EXPECT_NEAR(p.px.y, c.y, 0.08) << fx;
    // Confidence = sigmoid of the best cell's logit.
    const double d2 = std::pow(std::round(c.x) - c.x, 2) + std::pow(std::round(c.y) - c.y, 2);
    EXPECT_NEAR(p.confidence, 1 / (1 + std::exp(-(3.0 - d2 / (2 * 0.64)))), 1e-6);
  }
}

TEST(DecodeHeatmap, LowPeakIsAbsentAndBorderPeaksStayInside) {
  EXPECT_FALSE(DecodeHeatmap(Bump({96, 56}, {30, 30}, -2.0, 1.0), 2, 0.3).present);
  const ShaftPoint p = DecodeHeatmap(Bump({96, 56}, {0.0, 55.0}, 4.0, 1.0), 2, 0.3);
  ASSERT_TRUE(p.present);
  EXPECT_GE(p.px.x, 0.0);
  EXPECT_LE(p.px.y, 55.0);
  EXPECT_LT(std::hypot(p.px.x, p.px.y - 55.0), 1.0);  // the clipped window pulls inward
}

TEST(SoftArgmax, IsTheExpectedCellUnderTheSoftmaxOfTheWholeMap) {
  // A peaked bump far from the border: its centre, to sampling accuracy.
  const cv::Point2d c(21.3, 40.8);
  const cv::Point2d p = SoftArgmax(Bump({64, 64}, c, 8.0, 1.2));
  EXPECT_NEAR(p.x, c.x, 1e-3);
  EXPECT_NEAR(p.y, c.y, 1e-3);
  // A flat map: the centre of the map (why the refiner's logits must be
  // peaked, and why its loss is on this expectation itself).
  const cv::Point2d flat = SoftArgmax(cv::Mat(64, 48, CV_32F, cv::Scalar(3.0f)));
  EXPECT_NEAR(flat.x, 23.5, 1e-9);
  EXPECT_NEAR(flat.y, 31.5, 1e-9);
}

// An offset output [1, 8, h, w] whose channel c holds value(c, x, y) at cell (x, y).
cv::Mat OffsetMap(int h, int w, const std::function<float(int, int, int)>& value) {
  const int size[] = {1, 8, h, w};
  cv::Mat m(4, size, CV_32F);
  for (int c = 0; c < 8; ++c)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) m.ptr<float>(0, c)[y * w + x] = value(c, x, y);
  return m;
}

TEST(ReadOffsets, IsBilinearBetweenCellCentresAndHoldsTheEdgeCellBeyond) {
  // Values linear in the cell position: a bilinear read reproduces them
  // exactly between centres. Cell (x, y) is centred on input pixel
  // ((x + 0.5)·16 − 0.5, (y + 0.5)·16 − 0.5).
  const cv::Mat m = OffsetMap(12, 20, [](int c, int x, int y) { return 0.1f * c + 0.05f * x - 0.02f * y; });
  auto expect = [](int c, double gx, double gy) { return 64.0 * (0.1 * c + 0.05 * gx - 0.02 * gy); };
  const cv::Point2d p1_in(100.3, 57.9);
  const double gx = (p1_in.x + 0.5) / 16 - 0.5, gy = (p1_in.y + 0.5) / 16 - 0.5;
  const std::array<cv::Point2d, 4> rel = ReadOffsets(m, p1_in, 16, 64.0);
  for (int k = 0; k < 4; ++k) {
    EXPECT_NEAR(rel[k].x, expect(2 * k, gx, gy), 1e-4) << k;
    EXPECT_NEAR(rel[k].y, expect(2 * k + 1, gx, gy), 1e-4) << k;
  }
  // Left of the first centre and below the last: the edge cells' values.
  const std::array<cv::Point2d, 4> edge = ReadOffsets(m, {-3.0, 400.0}, 16, 64.0);
  EXPECT_NEAR(edge[1].x, expect(2, 0, 11), 1e-4);
  EXPECT_NEAR(edge[1].y, expect(3, 0, 11), 1e-4);
  // On the last centre exactly (no cell beyond it to blend with).
  const std::array<cv::Point2d, 4> last = ReadOffsets(m, {19.5 * 16 - 0.5, 11.5 * 16 - 0.5}, 16, 64.0);
  EXPECT_NEAR(last[3].y, expect(7, 19, 11), 1e-4);
}

// ONNX files are protobuf; write a minimal ModelProto by hand: ir_version
// (field 1), producer_name (2), and two metadata_props (14).
std::string Field(int field, const std::string& payload) {
  std::string s;
  s.push_back(static_cast<char>((field << 3) | 2));
  s.push_back(static_cast<char>(payload.size()));
  return s + payload;
}

TEST(TipPeakOnTheShaft, TakesARunnerUpBetweenTheBestAndTheShaftOnly) {
  // Frame 241 of seed 9031: the best tip peak at the dark end of closed
  // jaws, the junction (the true point 1) the runner-up up the shaft.
  auto peak = [](double u, double v, double logit) {
    ShaftPoint p;
    p.px = {u, v};
    p.confidence = 1.0 / (1.0 + std::exp(-logit));
    p.present = true;
    return p;
  };
  const cv::Point2d far(1144, 130);  // point 5's arg-max, far up the shaft
  std::vector<ShaftPoint> peaks = {peak(870, 546, -0.85), peak(990, 354, -1.07)};
  EXPECT_EQ(TipPeakOnTheShaft(peaks, far, 0.3), 1u);
  EXPECT_EQ(TipPeakOnTheShaft(peaks, far, 0.0), 0u);   // off
  EXPECT_EQ(TipPeakOnTheShaft(peaks, far, 0.1), 0u);   // 0.22 logits below the best: outside this margin
  peaks[1] = peak(1060, 354, -1.07);                    // 60 px off the shaft's line: another object
  EXPECT_EQ(TipPeakOnTheShaft(peaks, far, 0.3), 0u);
  peaks[1] = peak(830, 610, -1.07);                     // beyond the best, away from the shaft
  EXPECT_EQ(TipPeakOnTheShaft(peaks, far, 0.3), 0u);
  peaks[1] = peak(1120, 170, -1.07);                    // next to the far end: a point of the shaft, not its end
  EXPECT_EQ(TipPeakOnTheShaft(peaks, far, 0.3), 0u);
  EXPECT_EQ(TipPeakOnTheShaft({peaks[0]}, far, 0.3), 0u);
}

TEST(ReadOnnxMetadata, ReadsKeyValuePairsAndRefusesNonProtobuf) {
  const fs::path dir = fs::temp_directory_path() / "lapose_onnx_meta_test";
  fs::create_directories(dir);
  std::string bytes = "\x08\x07";
  bytes += Field(2, "lapose");
  bytes += Field(14, Field(1, "input_width") + Field(2, "384"));
  bytes += Field(14, Field(1, "classes") + Field(2, "p1,p2,p3,p4,p5"));
  std::ofstream((dir / "m.onnx").string(), std::ios::binary) << bytes;
  const auto meta = ReadOnnxMetadata((dir / "m.onnx").string());
  ASSERT_EQ(meta.size(), 2u);
  EXPECT_EQ(meta.at("input_width"), "384");
  EXPECT_EQ(meta.at("classes"), "p1,p2,p3,p4,p5");
  std::ofstream((dir / "bad.onnx").string(), std::ios::binary) << "\x0f\xff\xff";
  EXPECT_THROW(ReadOnnxMetadata((dir / "bad.onnx").string()), InputError);
  EXPECT_THROW(ReadOnnxMetadata((dir / "missing.onnx").string()), InputError);
  DetectorOptions o;
  o.model = (dir / "missing.onnx").string();
  EXPECT_THROW(MakePixelDetector(o), InputError);
  // A refiner given as the detector, and a missing refiner, are named.
  std::ofstream((dir / "refiner.onnx").string(), std::ios::binary)
      << "\x08\x07" + Field(14, Field(1, "lapose_format") + Field(2, "lapose-refiner-v1"));
  o.model = (dir / "refiner.onnx").string();
  try {
    MakePixelDetector(o);
    ADD_FAILURE() << "a refiner loaded as a detector";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--refiner"), std::string::npos) << e.what();
  }
  o.model = "model";
  o.refiner = (dir / "missing-refiner.onnx").string();
  try {
    MakePixelDetector(o);
    ADD_FAILURE() << "a missing refiner was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("missing-refiner.onnx"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

// A horizontal instrument on a mid-grey floor: the shaft (grey `shaft`,
// speckled by +-`speckle`) left of x = 300, the head (grey 200) from 300 to
// 360, 20 px tall; points 2-5 at 40 px spacing to the right of point 1
// (on the head) when `points_right`.
PixelDetection Instrument(cv::Mat* img, int shaft, int speckle, bool points_right) {
  *img = cv::Mat(240, 480, CV_8UC3, cv::Scalar::all(120));
  cv::rectangle(*img, cv::Rect(0, 110, 300, 20), cv::Scalar::all(shaft), cv::FILLED);
  for (int x = 0; x < 300; x += 2) (*img)(cv::Rect(x, 110, 1, 20)).setTo(cv::Scalar::all(std::min(255, shaft + speckle)));
  cv::rectangle(*img, cv::Rect(300, 110, 60, 20), cv::Scalar::all(200), cv::FILLED);
  PixelDetection d;
  for (int k = 0; k < 5; ++k) {
    d.points[k].present = true;
    d.points[k].confidence = 0.5;
    d.points[k].px = cv::Point2d(300 + (points_right ? 40.0 : -40.0) * k, 120);
  }
  return d;
}

TEST(OrientPointsByShading, ReflectsPointsLaidOnTheHeadAndOnlyThose) {
  cv::Mat img;
  // Points on the bright head: reflected onto the dark shaft, point 1 kept.
  PixelDetection d = Instrument(&img, 40, 0, true);
  ASSERT_TRUE(OrientPointsByShading(img, 25, &d));
  EXPECT_EQ(d.points[0].px, cv::Point2d(300, 120));
  for (int k = 1; k < 5; ++k) {
    ASSERT_TRUE(d.points[k].present);
    EXPECT_NEAR(d.points[k].px.x, 300 - 40.0 * k, 1e-9);
    EXPECT_NEAR(d.points[k].px.y, 120, 1e-9);
  }
  // Already on the shaft: left alone.
  d = Instrument(&img, 40, 0, false);
  const PixelDetection before = d;
  EXPECT_FALSE(OrientPointsByShading(img, 25, &d));
  for (int k = 0; k < 5; ++k) EXPECT_EQ(d.points[k].px, before.points[k].px);
  // Off, or too little contrast for the margin: left alone.
  d = Instrument(&img, 40, 0, true);
  EXPECT_FALSE(OrientPointsByShading(img, 0, &d));
  EXPECT_FALSE(OrientPointsByShading(img, 170, &d));
  // A "shaft" that is not dark and even (bright, or striped): no reflection.
  d = Instrument(&img, 130, 0, true);
  EXPECT_FALSE(OrientPointsByShading(img, 25, &d));
  d = Instrument(&img, 20, 120, true);
  EXPECT_FALSE(OrientPointsByShading(img, 25, &d));
}

TEST(OrientPointsByShading, LeavesNoPointOnBothSidesOfPointOne) {
  cv::Mat img;
  // On the shaft but point 3 on the head: not reflected, point 3 dropped.
  PixelDetection d = Instrument(&img, 40, 0, false);
  d.points[2].px.x = 300 + 30;
  EXPECT_FALSE(OrientPointsByShading(img, 25, &d));
  EXPECT_FALSE(d.points[2].present);
  for (int k : {0, 1, 3, 4}) {
    ASSERT_TRUE(d.points[k].present) << k;
    EXPECT_NEAR(d.points[k].px.x, 300 - 40.0 * k, 1e-9);
  }
  // On the head but point 4 already on the shaft: the others reflected onto
  // the shaft, point 4 left where it is.
  d = Instrument(&img, 40, 0, true);
  d.points[3].px.x = 300 - 70;
  ASSERT_TRUE(OrientPointsByShading(img, 25, &d));
  for (int k : {1, 2, 4}) {
    ASSERT_TRUE(d.points[k].present) << k;
    EXPECT_NEAR(d.points[k].px.x, 300 - 40.0 * k, 1e-9);
  }
  ASSERT_TRUE(d.points[3].present);
  EXPECT_NEAR(d.points[3].px.x, 230, 1e-9);
  // Too little contrast to decide: the side of the farthest point stands.
  d = Instrument(&img, 40, 0, false);
  d.points[1].px.x = 300 + 20;
  EXPECT_FALSE(OrientPointsByShading(img, 170, &d));
  EXPECT_FALSE(d.points[1].present);
  EXPECT_TRUE(d.points[4].present);
}

TEST(OrientPointsByShading, PullsTheFirstReflectedPointPastTheBorderOntoIt) {
  cv::Mat img;
  PixelDetection d = Instrument(&img, 40, 0, true);
  for (int k = 0; k < 5; ++k) d.points[k].px.x -= 200;  // point 1 at x = 100: its head is drawn at 300, so redraw
  img.setTo(cv::Scalar::all(120));
  cv::rectangle(img, cv::Rect(0, 110, 100, 20), cv::Scalar::all(40), cv::FILLED);
  cv::rectangle(img, cv::Rect(100, 110, 60, 20), cv::Scalar::all(200), cv::FILLED);
  ASSERT_TRUE(OrientPointsByShading(img, 25, &d));
  EXPECT_NEAR(d.points[1].px.x, 60, 1e-9);  // 100 - 40, inside
  EXPECT_NEAR(d.points[2].px.x, 20, 1e-9);
  ASSERT_TRUE(d.points[3].present);  // 100 - 120 = -20: pulled back onto x = 0
  EXPECT_NEAR(d.points[3].px.x, 0, 1e-9);
  EXPECT_NEAR(d.points[3].px.y, 120, 1e-9);
  EXPECT_FALSE(d.points[4].present);  // past it: dropped
}

// The segmentation contour reads the mask rasterized around the points:
// it must be the per-pixel lookup the width bound uses, inside the box, and
// nothing outside it.
TEST(ShaftMaskLogits, FrameMaskIsThePixelLookupInsideItsBoxOnly) {
  ShaftMaskLogits m;
  m.logits = cv::Mat(24, 40, CV_32F);
  for (int y = 0; y < m.logits.rows; ++y)
    for (int x = 0; x < m.logits.cols; ++x)  // a diagonal band of "shaft", logit 0 on its borders
      m.logits.at<float>(y, x) = static_cast<float>(6.0 - std::abs(x - 1.5 * y));
  m.cells_per_px = 1.0 / 6;  // a 240x144 frame
  const cv::Size frame(240, 144);
  const cv::Rect box(30, 20, 150, 100);
  const cv::Mat mask = m.FrameMask(frame, box);
  ASSERT_EQ(mask.size(), frame);
  ASSERT_EQ(mask.type(), CV_8U);
  int on = 0, disagree = 0, outside = 0;
  for (int y = 0; y < frame.height; ++y)
    for (int x = 0; x < frame.width; ++x) {
      const bool v = mask.at<uint8_t>(y, x) != 0;
      if (!box.contains({x, y})) {
        outside += v;
        continue;
      }
      on += v;
      disagree += v != m.On(x, y);
    }
  EXPECT_EQ(outside, 0);
  EXPECT_GT(on, 2000);
  // Up to the warp's 1/32-cell interpolation grid at the band's borders.
  EXPECT_LT(disagree, on / 100);
  EXPECT_EQ(cv::countNonZero(m.FrameMask(frame, cv::Rect(300, 0, 10, 10))), 0);  // a box off the frame
}

TEST(DetectorOptions, RefusesBadValues) {
  DetectorOptions o;
  o.format = "tflite";
  EXPECT_THROW(o.Check(), InputError);
  o = DetectorOptions();
  o.yolo_input_width = 500;
  EXPECT_THROW(o.Check(), InputError);
  o = DetectorOptions();
  o.refiner = "";
  EXPECT_THROW(o.Check(), InputError);
  o = DetectorOptions();
  o.orient_min_contrast = -1;
  EXPECT_THROW(o.Check(), InputError);
  for (int views : {0, 3, 16}) {
    o = DetectorOptions();
    o.refiner_views = views;
    EXPECT_THROW(o.Check(), InputError) << views;
  }
  for (int views : {0, 3, 8}) {
    o = DetectorOptions();
    o.detector_views = views;
    EXPECT_THROW(o.Check(), InputError) << views;
  }
  for (int views : {1, 2, 4}) {
    o = DetectorOptions();
    o.detector_views = views;
    EXPECT_NO_THROW(o.Check()) << views;
  }
  for (double jump : {-0.01, 1.5}) {
    o = DetectorOptions();
    o.recheck_jump_fraction = jump;
    EXPECT_THROW(o.Check(), InputError) << jump;
  }
}

// Each of the eight views is a different image of the crop, and a point
// found in a view maps back onto the crop pixel it came from.
TEST(RefinerViews, AreTheEightFlipsAndTransposesAndMapBack) {
  const int n = 64;
  const cv::Point marked(11, 40);
  cv::Mat crop(n, n, CV_8UC3, cv::Scalar::all(0));
  crop.at<cv::Vec3b>(marked) = cv::Vec3b(255, 128, 7);
  std::vector<cv::Point> seen;
  for (int i = 0; i < 8; ++i) {
    cv::Mat view;
    ApplyRefinerView(crop, i, &view);
    ASSERT_EQ(view.size(), crop.size());
    cv::Mat grey;
    cv::extractChannel(view, grey, 0);
    cv::Point at;
    cv::minMaxLoc(grey, nullptr, nullptr, nullptr, &at);
    EXPECT_EQ(view.at<cv::Vec3b>(at), cv::Vec3b(255, 128, 7)) << i;  // channels untouched
    for (const cv::Point& s : seen) EXPECT_NE(at, s) << "view " << i << " repeats another";
    seen.push_back(at);
    const cv::Point2d back = UndoRefinerView(cv::Point2d(at), i, n);
    EXPECT_DOUBLE_EQ(back.x, marked.x) << i;
    EXPECT_DOUBLE_EQ(back.y, marked.y) << i;
  }
  // The crop itself is left as it was (a transposed view must not be made in place).
  EXPECT_EQ(cv::countNonZero(crop.reshape(1)), 3);
  EXPECT_EQ(crop.at<cv::Vec3b>(marked), cv::Vec3b(255, 128, 7));
}

}  // namespace
}  // namespace lapose
