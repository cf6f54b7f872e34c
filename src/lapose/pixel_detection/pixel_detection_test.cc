#include "lapose/pixel_detection/pixel_detection.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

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

// ONNX files are protobuf; write a minimal ModelProto by hand: ir_version
// (field 1), producer_name (2), and two metadata_props (14).
std::string Field(int field, const std::string& payload) {
  std::string s;
  s.push_back(static_cast<char>((field << 3) | 2));
  s.push_back(static_cast<char>(payload.size()));
  return s + payload;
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
}

}  // namespace
}  // namespace lapose
