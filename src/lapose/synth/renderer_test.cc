#include "lapose/synth/renderer.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "lapose/synth/generator.h"

namespace lapose {
namespace {

// A clean, small scene: plain screen, no noise, no lens falloff, no blur,
// no shadow, so the only thing an edge can be is the tool's outline.
struct CleanScene {
  GeneratorOptions o;
  std::vector<CameraSetup> cams;
  CleanScene(bool distortion) {
    o.image_width = 640;
    o.image_height = 360;
    o.scopes[0].distortion = distortion ? std::vector<double>{-0.15, 0.04, 0.0005, -0.0003, 0.0} : std::vector<double>{};
    o.scopes[0].circular_field_probability = 0;
    o.render.read_noise = o.render.shot_noise = 0;
    o.render.vignetting = 0;
    o.render.motion_blur = false;
    o.render.shadows = false;
    cams = MakeCameraSetups(o);
  }
};

double LinearGrey(const cv::Mat& lin, double u, double v) {
  cv::Mat patch;
  cv::getRectSubPix(lin, cv::Size(1, 1), cv::Point2f(static_cast<float>(u), static_cast<float>(v)), patch);
  return patch.at<float>(0, 0);
}

// Signed distance (px, + outward) of the rendered outline from the analytic
// contour, sampled along both shaft edges: the 50 % crossing of the linear
// intensity across each true contour (the projection of the 3D tangent line,
// curved under distortion). Samples without contrast are skipped.
std::vector<double> SilhouetteOffsets(const CameraSetup& cam, const ToolPose& pose, const cv::Mat& bgr) {
  std::vector<double> out;
  cv::Mat grey, lin;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(lin, CV_32F, 1.0 / 255);
  cv::pow(lin, 2.2, lin);
  const auto edges3d = *ShaftTangentEdges(pose, 2.5);
  const Eigen::Vector3d mid3d = pose.tip_in_cam_mm + 20 * pose.axis_in_cam;
  for (const auto& e : edges3d) {
    for (double along = 8; along <= 36; along += 4) {
      const Eigen::Vector3d P = e.point_at_tip_mm + along * pose.axis_in_cam;
      const cv::Point2d c = cam.model.Project(P);
      const cv::Point2d c2 = cam.model.Project(P + 0.5 * pose.axis_in_cam);
      if (!cam.model.InImage(c, 10)) continue;
      cv::Point2d n(-(c2.y - c.y), c2.x - c.x);
      n *= 1.0 / std::hypot(n.x, n.y);
      const cv::Point2d m = cam.model.Project(mid3d);
      if ((c - m).dot(n) < 0) n = -n;  // n points out of the shaft
      const double inner = LinearGrey(lin, c.x - 4.0 * n.x, c.y - 4.0 * n.y);
      const double outer = LinearGrey(lin, c.x + 5.0 * n.x, c.y + 5.0 * n.y);
      if (outer - inner < 0.05) continue;  // not enough contrast to measure
      const double half = 0.5 * (inner + outer);
      for (double d = -3.0; d <= 3.0; d += 0.02) {
        const double a = LinearGrey(lin, c.x + d * n.x, c.y + d * n.y);
        const double b = LinearGrey(lin, c.x + (d + 0.02) * n.x, c.y + (d + 0.02) * n.y);
        if ((a - half) * (b - half) <= 0) {
          out.push_back(d + 0.02 * (half - a) / (b - a + 1e-12));
          break;
        }
      }
    }
  }
  return out;
}

class RendererEdges : public ::testing::TestWithParam<bool> {};

TEST_P(RendererEdges, SilhouetteLiesOnTheAnalyticContourAndPoint1OnTheJunction) {
  CleanScene s(GetParam());
  const CameraSetup& cam = s.cams[0];
  ToolGeometry tool(s.o.tool);
  SceneRenderer r(cam, tool, s.o.render);
  FloorTexture tex = MakeFloorTexture(BackgroundKind::kPlainScreen, {340, 280}, {0, 0}, 3);
  tex.albedo.setTo(cv::Scalar::all(0.5));  // a bright screen: high contrast at the outline
  tex.screen_albedo = cv::Vec3f(0.5f, 0.5f, 0.5f);
  r.SetBackground(tex);
  const ToolMotion motion = ToolMotion::Create(PathKind::kCircle, s.o.workspace, s.o.motion, 50, 5, 9);
  int edges_checked = 0, junctions_checked = 0;
  double worst_px = 0;
  for (int k = 0; k < 6; ++k) {
    const ToolStateWorld st = motion.At(0.7 * k);
    FrameRequest req;
    req.pose = req.pose_exposure_start = req.pose_exposure_end = ToolPoseInCam(cam, st);
    const RenderedFrame img = r.Render(req, ToolAppearance{});
    const GroundTruthRow gt = MakeGroundTruth(cam, req.pose, true, 2.5, 10.0, img.labels);
    if (!gt.visible || !gt.edges_valid) continue;
    for (const double offset_px : SilhouetteOffsets(cam, req.pose, img.bgr)) {
      EXPECT_LT(std::abs(offset_px), 0.5) << "edge off the analytic contour";
      worst_px = std::max(worst_px, std::abs(offset_px));
      ++edges_checked;
    }
    // Junction: walking the projected axis from point 2 toward the tip, the
    // labels change from shaft to head where the near rim T − r·e1 projects.
    const cv::Point2d rim = cam.model.Project(NearRimPoint(req.pose, 2.5));
    const cv::Point2d p1(gt.points[0].u_px, gt.points[0].v_px);
    const cv::Point2d p2 = cam.model.Project(req.pose.tip_in_cam_mm + 5.0 * req.pose.axis_in_cam);
    cv::Point2d dir = p1 - p2;
    const double len = std::hypot(dir.x, dir.y);
    dir *= 1.0 / len;
    double transition = -1;
    for (double d = 0; d < len + 20; d += 0.1) {
      const cv::Point2d q = p2 + d * dir;
      if (!cam.model.InImage(q, 1)) break;
      if (img.labels.at<uint8_t>(cvRound(q.y), cvRound(q.x)) == 2) {
        transition = d;
        break;
      }
    }
    ASSERT_GE(transition, 0) << "no shaft/head transition along the midline";
    const double rim_d = (rim - p2).dot(dir);
    EXPECT_NEAR(transition, rim_d, 1.0);
    // Point 1 is the axis point of that rim: within the projected shaft radius of it.
    const double r_px = cam.model.fx() * 2.5 / req.pose.tip_in_cam_mm.z();
    EXPECT_LT(std::hypot(p1.x - rim.x, p1.y - rim.y), 1.2 * r_px);
    ++junctions_checked;
  }
  EXPECT_GE(edges_checked, 20);
  EXPECT_GE(junctions_checked, 3);
  RecordProperty("worst_edge_offset_px", std::to_string(worst_px));
}

INSTANTIATE_TEST_SUITE_P(WithAndWithoutDistortion, RendererEdges, ::testing::Values(false, true));

// Motion blur spreads the tool along its motion over the exposure, around the
// mid-exposure pose that the labels describe: the blurred outline's 50 %
// crossing stays on that pose's contour (a symmetric blur moves no edge).
TEST(Renderer, MotionBlurIsCentredOnTheMidExposurePose) {
  CleanScene s(false);
  s.o.render.motion_blur = true;
  s.o.render.exposure_time_s = 0.02;
  const CameraSetup& cam = s.cams[0];
  ToolGeometry tool(s.o.tool);
  SceneRenderer r(cam, tool, s.o.render);
  FloorTexture tex = MakeFloorTexture(BackgroundKind::kPlainScreen, {340, 280}, {0, 0}, 3);
  tex.albedo.setTo(cv::Scalar::all(0.5));
  tex.screen_albedo = cv::Vec3f(0.5f, 0.5f, 0.5f);
  r.SetBackground(tex);
  const ToolMotion motion = ToolMotion::Create(PathKind::kCircle, s.o.workspace, s.o.motion, 50, 5, 9);
  int checked = 0;
  double sum = 0, worst = 0;
  for (int k = 0; k < 8; ++k) {
    FrameRequest req;
    req.pose = ToolPoseInCam(cam, motion.At(0.6 * k));
    // Sideways motion of a few (non-integer) pixels across the shaft during the exposure.
    const Eigen::Vector3d side = req.pose.axis_in_cam.cross(Eigen::Vector3d::UnitZ()).normalized();
    const double shift_mm = (0.9 + 0.37 * k) * req.pose.tip_in_cam_mm.z() / cam.model.fx();
    req.pose_exposure_start = req.pose_exposure_end = req.pose;
    req.pose_exposure_start.tip_in_cam_mm -= 0.5 * shift_mm * side;
    req.pose_exposure_end.tip_in_cam_mm += 0.5 * shift_mm * side;
    const RenderedFrame img = r.Render(req, ToolAppearance{});
    for (const double offset_px : SilhouetteOffsets(cam, req.pose, img.bgr)) {
      sum += offset_px;
      worst = std::max(worst, std::abs(offset_px));
      ++checked;
    }
  }
  ASSERT_GE(checked, 30);
  // Blur widens the transition, it must not move it.
  EXPECT_LT(worst, 0.5);
  EXPECT_LT(std::abs(sum / checked), 0.1);
  RecordProperty("worst_edge_offset_px", std::to_string(worst));
}

TEST(Renderer, UserImageBackgroundIsUsed) {
  CleanScene s(false);
  ToolGeometry tool(s.o.tool);
  SceneRenderer r(s.cams[0], tool, s.o.render);
  cv::Mat magenta(200, 300, CV_8UC3, cv::Scalar(200, 30, 210));
  r.SetBackground(MakeFloorTexture(BackgroundKind::kPlainScreen, {340, 280}, {0, 0}, 3), magenta);
  FrameRequest req;
  req.tool_present = false;
  const RenderedFrame img = r.Render(req, ToolAppearance{});
  const cv::Vec3b c = img.bgr.at<cv::Vec3b>(180, 320);
  EXPECT_GT(c[0], 150);
  EXPECT_LT(c[1], 80);
  EXPECT_GT(c[2], 150);
  EXPECT_EQ(cv::countNonZero(img.labels), 0);
}

}  // namespace
}  // namespace lapose
