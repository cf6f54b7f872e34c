#include "lapose/pose_estimation/pose_estimation.h"

#include <gtest/gtest.h>

#include "lapose/synth/tool_model.h"
#include "lapose/util/error.h"
#include "lapose/util/random.h"

namespace lapose {
namespace {

// Exact inputs for a pose: the projections of the two tangent lines and of the
// near rim point, as an ideal edge and tip detector would return them.
PoseEstimationInput ExactInput(const ToolPose& pose, const CameraModel& cam, double r) {
  const auto edges = *ShaftTangentEdges(pose, r);
  PoseEstimationInput in;
  ImageSegment seg[2];
  for (int i = 0; i < 2; ++i) {
    seg[i].tip_px = cam.Project(edges[i].point_at_tip_mm);
    seg[i].base_px = cam.Project(edges[i].point_at_tip_mm + 40.0 * pose.axis_in_cam);
  }
  in.left = seg[0];
  in.right = seg[1];
  in.junction_px = cam.Project(NearRimPoint(pose, r));
  return in;
}

ToolPose BoxTrainerPose(Rng& rng) {
  // Tip in a 60 mm cube 65-110 mm deep, shaft through an incision on the lid.
  ToolPose p;
  p.tip_in_cam_mm = {rng.Uniform(-30, 30), rng.Uniform(-30, 30), rng.Uniform(65, 110)};
  const Eigen::Vector3d incision(rng.Uniform(-120, 120), rng.Uniform(-160, -90), rng.Uniform(-20, 40));
  p.axis_in_cam = (incision - p.tip_in_cam_mm).normalized();
  return p;
}

TEST(PoseEstimation, ExactInputsGiveTheExactPose) {
  const CameraModel cam(1920, 1080, 1371, 1369, 958.7, 540.9, {-0.12, 0.03, 0.0004, -0.0002, 0.0});
  PoseEstimator est{PoseEstimationOptions{}};
  Rng rng(2024);
  double worst_mm = 0, worst_deg = 0, paper_sum = 0;
  int n = 0;
  for (int i = 0; i < 1000; ++i) {
    const ToolPose pose = BoxTrainerPose(rng);
    const PoseEstimationInput in = ExactInput(pose, cam, 2.5);
    const PoseEstimate e = est.Process(in, cam);
    ASSERT_TRUE(e.ok) << e.reason;
    const double err_mm = (e.tip_in_cam_mm - pose.tip_in_cam_mm).norm();
    const double err_deg = std::acos(std::clamp(e.axis_in_cam.dot(pose.axis_in_cam), -1.0, 1.0)) * 180 / M_PI;
    EXPECT_LT(err_mm, 1e-3);
    EXPECT_LT(err_deg, 1e-3);
    worst_mm = std::max(worst_mm, err_mm);
    worst_deg = std::max(worst_deg, err_deg);
    // The paper's printed formula on the same exact inputs.
    const auto edges = *ShaftTangentEdges(pose, 2.5);
    const Eigen::Vector3d paper = PaperTipFormula(edges[0].plane_normal, edges[1].plane_normal, pose.axis_in_cam,
                                                  cam.BackProject(in.junction_px), 2.5);
    paper_sum += (paper - pose.tip_in_cam_mm).norm();
    ++n;
  }
  RecordProperty("worst_tip_error_mm", std::to_string(worst_mm));
  RecordProperty("worst_axis_error_deg", std::to_string(worst_deg));
  RecordProperty("paper_formula_mean_error_mm", std::to_string(paper_sum / n));
  // The printed formula's correction along the ray leaves millimetres of error.
  EXPECT_GT(paper_sum / n, 0.5);
}

TEST(PoseEstimation, ImpossibleInputsGiveNoPoseWithAReason) {
  const CameraModel cam = CameraModel::FromHorizontalFov(1920, 1080, 70);
  PoseEstimator est{PoseEstimationOptions{}};
  PoseEstimationInput in;
  in.left = {{100, 100}, {100, 100}};  // a segment of zero length
  in.right = {{200, 100}, {200, 500}};
  in.junction_px = {150, 100};
  PoseEstimate e = est.Process(in, cam);
  EXPECT_FALSE(e.ok);
  EXPECT_FALSE(e.reason.empty());
  EXPECT_TRUE(e.tip_in_cam_mm.allFinite());
  // Parallel identical edges: no width, no depth.
  in.left = {{100, 100}, {100, 500}};
  in.right = {{100.0, 100}, {100.0, 500}};
  e = est.Process(in, cam);
  EXPECT_FALSE(e.ok);
  in.junction_px = {std::nan(""), 0};
  EXPECT_FALSE(est.Process(in, cam).ok);
  PoseEstimationOptions bad;
  bad.shaft_radius_mm = -1;
  EXPECT_THROW(bad.Check(), InputError);
}

}  // namespace
}  // namespace lapose
