#include "lapose/annotate/annotate.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "lapose/dataset/dataset.h"
#include "lapose/util/error.h"

namespace lapose {
namespace fs = std::filesystem;
namespace {

TEST(Annotate, RealRigPosesBecomeTheSameDatasetFormat) {
  const fs::path root = fs::temp_directory_path() / "lapose_annotate";
  fs::remove_all(root);
  fs::create_directories(root / "frames");
  for (int i = 0; i < 4; ++i)
    cv::imwrite((root / "frames" / ("f" + std::to_string(i) + ".png")).string(), cv::Mat(360, 640, CV_8UC3, cv::Scalar(i * 40)));
  const CameraModel cam = CameraModel::FromHorizontalFov(640, 360, 70);
  cam.Save((root / "cam.yaml").string());
  std::ofstream(root / "poses.csv") << "frame,tip_x_mm,tip_y_mm,tip_z_mm,axis_x,axis_y,axis_z,jaw_opening_deg\n"
                                       "0,0,0,100,0,-0.6,-0.8,0\n"
                                       "2,5,-3,90,0.3,-0.6,-0.74,30\n";
  AnnotateOptions o;
  o.input = (root / "frames").string();
  o.poses_csv = (root / "poses.csv").string();
  o.camera_yaml = (root / "cam.yaml").string();
  o.out_dir = (root / "out").string();
  const AnnotateReport rep = Annotate(o);
  EXPECT_EQ(rep.frames_read, 4);
  EXPECT_EQ(rep.frames_labelled, 2);
  EXPECT_EQ(rep.frames_without_pose, 2);
  const Dataset ds = Dataset::Open(o.out_dir);
  ASSERT_EQ(ds.rows().size(), 2u);
  EXPECT_EQ(ds.rows()[1].frame, 2);
  const cv::Point2d p = cam.Project(Eigen::Vector3d(5, -3, 90));
  EXPECT_NEAR(ds.rows()[1].points[0].u_px, p.x, 1e-3);
  EXPECT_TRUE(ds.rows()[1].JawOpen());
  EXPECT_FALSE(ReadYolo((fs::path(o.out_dir) / "labels/cam0/000002.txt").string()).empty());

  std::ofstream(root / "bad.csv") << "frame,tip_x_mm,tip_y_mm\n0,1,2\n";
  o.poses_csv = (root / "bad.csv").string();
  o.overwrite = true;
  try {
    Annotate(o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("tip_z_mm"), std::string::npos);
  }
}

}  // namespace
}  // namespace lapose
