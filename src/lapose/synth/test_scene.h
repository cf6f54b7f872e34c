// For tests: frames of the analytic renderer on a bright, shadowless, noiseless
// plain screen with their exact ground truth, so that a module's error is its
// own (the renderer's outlines are within 0.25 px of the true contour).
#pragma once

#include <opencv2/imgproc.hpp>
#include <vector>

#include "lapose/synth/generator.h"

namespace lapose {

struct TestFrame {
  cv::Mat bgr;
  cv::Mat labels;
  GroundTruthRow gt;
  ToolPose pose;
};

// `distortion`: the scope's coefficients (OpenCV order; none by default).
inline std::vector<TestFrame> CleanTestFrames(int count, uint64_t seed, CameraModel* camera,
                                              const std::vector<double>& distortion = {}) {
  GeneratorOptions g;
  g.scopes.resize(1);
  g.scopes[0].distortion = distortion;
  g.scopes[0].circular_field_probability = 0;
  g.render.shadows = false;
  g.render.read_noise = g.render.shot_noise = 0;
  g.render.motion_blur = false;
  const CameraSetup cam = MakeCameraSetups(g)[0];
  *camera = cam.model;
  ToolGeometry tool(g.tool);
  SceneRenderer renderer(cam, tool, g.render);
  FloorTexture tex = MakeFloorTexture(BackgroundKind::kPlainScreen, {340, 280}, {0, 0}, seed);
  tex.albedo.setTo(cv::Scalar::all(0.45));
  renderer.SetBackground(tex);
  const ToolMotion motion = ToolMotion::Create(PathKind::kSpiral, g.workspace, g.motion, 50, 10, seed);
  std::vector<TestFrame> out;
  for (int k = 0; k < count; ++k) {
    const ToolStateWorld st = motion.At(1.7 * k);
    FrameRequest req;
    req.pose = req.pose_exposure_start = req.pose_exposure_end = ToolPoseInCam(cam, st);
    RenderedFrame img = renderer.Render(req, ToolAppearance{});
    TestFrame f{img.bgr, img.labels, MakeGroundTruth(cam, req.pose, true, g.tool.shaft_radius_mm, 10.0, img.labels),
                req.pose};
    if (f.gt.NumPointsPresent() == 5 && f.gt.edges_valid) out.push_back(f);
  }
  return out;
}

// The frame with a decoy under its shaft: the shaft's outline widened to
// twice its width, in a grey darker than the floor, the shaft drawn over it
// again (a shadow cast on both sides: the edge search prefers its pair,
// whose pose is tens of mm too near).
inline cv::Mat WithDecoyBand(const TestFrame& f) {
  cv::Mat bgr = f.bgr.clone();
  const cv::Point2d l0(f.gt.edge_left.u0_px, f.gt.edge_left.v0_px), l1(f.gt.edge_left.u1_px, f.gt.edge_left.v1_px);
  const cv::Point2d r0(f.gt.edge_right.u0_px, f.gt.edge_right.v0_px), r1(f.gt.edge_right.u1_px, f.gt.edge_right.v1_px);
  const cv::Point2d m0 = 0.5 * (l0 + r0), m1 = 0.5 * (l1 + r1);
  std::vector<cv::Point> band = {m0 + 2.0 * (l0 - m0), m1 + 2.0 * (l1 - m1), m1 + 2.0 * (r1 - m1), m0 + 2.0 * (r0 - m0)};
  cv::fillConvexPoly(bgr, band, cv::Scalar::all(70), cv::LINE_AA);
  f.bgr.copyTo(bgr, f.labels > 0);
  return bgr;
}

}  // namespace lapose
