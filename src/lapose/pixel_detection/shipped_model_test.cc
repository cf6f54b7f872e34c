// The shipped model (models/lapose-detector.onnx) against the floor that CI
// holds it to. Needs the committed model; see models/README.md.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "lapose/dataset/dataset.h"
#include "lapose/pixel_detection/pixel_detection.h"
#include "lapose/synth/generator.h"

namespace lapose {
namespace {
namespace fs = std::filesystem;

// The shipped model on frames it never saw: the floor CI holds it to
// (issue 4: detection >= 95 %, median point error <= 3 px at 1080p), and no
// points on tool-free frames.
TEST(ShippedModel, FindsTheShaftPointsOnFreshFrames) {
  const std::string path = ResolveModelPath("model");
  ASSERT_TRUE(fs::exists(path)) << path << " missing: the shipped model belongs in models/";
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
  const fs::path dir = fs::temp_directory_path() / "lapose_shipped_model_test";
  fs::remove_all(dir);
  ASSERT_TRUE(GenerateDataset(g, dir.string(), true, false).complete);
  const Dataset ds = Dataset::Open(dir.string());
  DetectorOptions o;
  auto det = MakePixelDetector(o);
  EXPECT_DOUBLE_EQ(det->point_spacing_mm(), 10.0);
  int with_tool = 0, detected = 0;
  std::vector<double> err;
  for (const auto& row : ds.rows()) {
    const cv::Mat bgr = cv::imread((dir / row.image).string());
    const PixelDetection d = det->Detect(bgr);
    if (row.NumPointsPresent() < 2) continue;
    ++with_tool;
    detected += d.NumPresent() >= 2;
    for (int k = 0; k < 5; ++k)
      if (row.points[k].present && d.points[k].present)
        err.push_back(std::hypot(d.points[k].px.x - row.points[k].u_px, d.points[k].px.y - row.points[k].v_px));
    EXPECT_EQ(d.shaft_mask.size(), bgr.size());
  }
  ASSERT_GT(with_tool, 10);
  ASSERT_FALSE(err.empty());
  std::nth_element(err.begin(), err.begin() + err.size() / 2, err.end());
  EXPECT_GE(static_cast<double>(detected) / with_tool, 0.95);
  EXPECT_LE(err[err.size() / 2], 3.0);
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

}  // namespace
}  // namespace lapose
