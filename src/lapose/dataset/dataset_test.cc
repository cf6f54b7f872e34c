#include "lapose/dataset/dataset.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "lapose/util/error.h"

namespace lapose {
namespace fs = std::filesystem;
namespace {

TEST(Dataset, GroundTruthRowRoundTrips) {
  GroundTruthRow r;
  r.frame = 12;
  r.camera = 2;
  r.sequence = 1;
  r.time_s = 0.4;
  r.image = "images/cam2/000012.jpg";
  r.mask = "masks/cam2/000012.png";
  r.visible = true;
  r.tip_in_cam_mm = {1.25, -3.5, 98.125};
  r.axis_in_cam = Eigen::Vector3d(0.1, -0.7, -0.3).normalized();
  r.jaw_opening_deg = 31.5;
  r.points[0] = {100.5, 200.25, true};
  r.points[3] = {0, 0, false};
  r.edges_valid = true;
  r.edge_left = {1, 2, 3, 4};
  r.edge_right = {5, 6, 7, 8};
  r.background = "abdomen";
  r.path = "spiral";
  const fs::path p = fs::temp_directory_path() / "lapose_gt.csv";
  std::ofstream(p) << GroundTruthCsvHeader() << FormatGroundTruthRow(r);
  const auto rows = ReadGroundTruthCsv(p.string());
  ASSERT_EQ(rows.size(), 1u);
  const auto& b = rows[0];
  EXPECT_EQ(b.frame, 12);
  EXPECT_EQ(b.camera, 2);
  EXPECT_EQ(b.image, r.image);
  EXPECT_NEAR((b.tip_in_cam_mm - r.tip_in_cam_mm).norm(), 0, 1e-6);
  EXPECT_NEAR((b.axis_in_cam - r.axis_in_cam).norm(), 0, 1e-8);
  EXPECT_TRUE(b.JawOpen());
  EXPECT_TRUE(b.points[0].present);
  EXPECT_FALSE(b.points[3].present);
  EXPECT_DOUBLE_EQ(b.edge_right.v1_px, 8);
  EXPECT_EQ(b.path, "spiral");
}

TEST(Dataset, MalformedFilesAreNamedWithTheirLine) {
  const fs::path p = fs::temp_directory_path() / "lapose_bad_gt.csv";
  std::ofstream(p) << GroundTruthCsvHeader() << "1,2,3\n";
  try {
    ReadGroundTruthCsv(p.string());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("line 2"), std::string::npos);
  }
  const fs::path d = fs::temp_directory_path() / "lapose_no_manifest";
  fs::create_directories(d);
  try {
    Dataset::Open(d.string());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("incomplete"), std::string::npos);
  }
}

TEST(Dataset, YoloBoxesAreCentredOnThePointAndReachTheHead) {
  GroundTruthRow r;
  r.points[0] = {100, 100, true};
  r.points[1] = {140, 70, true};
  r.points[2] = {5, 5, true};  // near the corner: shrunk symmetrically
  const auto boxes = MakeYoloBoxes(r, 640, 480, 12);
  ASSERT_EQ(boxes.size(), 3u);
  EXPECT_NEAR(boxes[1].cx * 640 - 0.5, 140, 1e-9);
  EXPECT_NEAR(boxes[1].w * 640 / 2, 40 + 12, 1e-9);  // reaches 12 px beyond the tip
  EXPECT_NEAR(boxes[1].h * 480 / 2, 30 + 12, 1e-9);
  EXPECT_NEAR(boxes[2].w * 640 / 2, 5.5, 1e-9);
  const fs::path p = fs::temp_directory_path() / "lapose_yolo.txt";
  std::ofstream(p) << FormatYolo(boxes);
  const auto back = ReadYolo(p.string());
  ASSERT_EQ(back.size(), 3u);
  EXPECT_EQ(back[2].cls, 2);
  EXPECT_NEAR(back[1].h, boxes[1].h, 1e-6);
}

}  // namespace
}  // namespace lapose
