// Module 5 of the reference paper (Sec. III-B5): the tooltip's 3D pose from the
// two shaft edge lines, the shaft/head junction pixel, the camera model and the
// known shaft radius.
//
// The geometry is exact (shared/design/geometry.md): each edge line
// back-projects to a plane through the camera centre tangent to the shaft;
// with normals oriented toward the shaft, the axis direction is their cross
// product, the axis point nearest the camera is X_P = d·(n_L + n_R)/|n_L + n_R|
// with d = r·sqrt(2 / (1 + n_L·n_R)), and the tip follows from the junction
// ray, which passes through the near rim T − r·e1:
//   Q = the point where the junction ray meets the axis,
//   T = Q − a·(Q·a)·r/d.
// The paper's printed formula applies a correction of r/tan θ12 along the
// viewing ray instead of along the axis, about 2 mm off in a box trainer;
// PaperTipFormula() keeps it for comparison (see the test).
//
// Thread-compatible, single-threaded, no state between frames.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>

#include "lapose/camera/camera.h"

namespace lapose {

struct PoseEstimationOptions {
  // Radius of the instrument's shaft (mm): 2.5 for a 5 mm instrument.
  double shaft_radius_mm = 2.5;
  // Smallest angle between the two edge planes (deg). Below it the shaft is
  // too far or too thin in the image for its depth to mean anything.
  double min_plane_angle_deg = 0.3;
  // Largest angle between the axis and the viewing ray of the junction (deg)
  // beyond which the tool points (nearly) at the camera: the near-rim
  // assumption fails and the pose is refused.
  double max_axis_to_ray_angle_deg = 170.0;
  void Check() const;
};

// An image line through two pixels (distorted image): the "tip" end nearer
// the head, the "base" end toward the handle (Algorithm 1's X_L-Tip, X_L-Base).
struct ImageSegment {
  cv::Point2d tip_px;
  cv::Point2d base_px;
};

struct PoseEstimationInput {
  ImageSegment left;
  ImageSegment right;
  cv::Point2d junction_px;  // the tip-detection module's X_M-Tip
};

struct PoseEstimate {
  bool ok = false;
  std::string reason;  // why there is no pose, when !ok
  Eigen::Vector3d tip_in_cam_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_in_cam = Eigen::Vector3d::Zero();  // unit, tip -> handle
  double axis_distance_mm = 0;  // d: distance from the camera centre to the axis
};

class PoseEstimator {
 public:
  explicit PoseEstimator(const PoseEstimationOptions& options);
  PoseEstimate Process(const PoseEstimationInput& input, const CameraModel& camera) const;

 private:
  PoseEstimationOptions o_;
};

// The reference paper's Sec. III-B5 tip formula (for comparison only):
// X_Tip = X_M + n1·(((X_P − X_M) × n2)·(n1 × n2))/|n1 × n2|² − n2·r/tan θ12.
// Its first two terms place the junction ray's meeting point with the axis
// (Q); the correction r/tan θ12 then goes along the ray n2, not the axis.
// Arguments: the oriented plane normals, the axis n1 and the junction ray n2.
Eigen::Vector3d PaperTipFormula(const Eigen::Vector3d& n_left, const Eigen::Vector3d& n_right,
                                const Eigen::Vector3d& axis, const Eigen::Vector3d& junction_ray, double radius_mm);

}  // namespace lapose
