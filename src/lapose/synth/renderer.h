// Renders one scope's view of the box trainer: floor phantom, instrument,
// its soft shadow, scope light, lens and sensor.
//
// Each pixel's viewing ray comes from the camera model (distortion included),
// so the instrument appears exactly where projecting the ground truth puts it.
// The shaft is ray-cast in closed form; pixels on an outline are
// supersampled (3×3) so edges sit where the analytic contour lies.
// Light: a small spherical source at the scope tip (inverse-square falloff and
// a spot cone), hence shadows close to the tool. Motion blur: the tool layer
// (premultiplied colour and coverage) is smeared along the tip's image motion
// during the exposure and composited over the static background; ground truth
// is the pose at mid-exposure.
#pragma once

#include <Eigen/Core>
#include <array>
#include <opencv2/core.hpp>

#include "lapose/camera/camera.h"
#include "lapose/synth/background.h"
#include "lapose/synth/tool_model.h"

namespace lapose {

struct RenderOptions {
  // Scope light position relative to the optical centre (camera frame, mm):
  // the fibre-optic ring sits a few mm from the lens, which lets shadows show.
  std::array<double, 3> light_offset_mm = {5.0, -4.0, 0.0};
  // Radius of the light source (mm): sets the width of the shadows' penumbra.
  double light_radius_mm = 1.5;
  // Spot cone: irradiance ∝ cos^k of the angle from the optical axis.
  double light_spot_exponent = 2.0;
  // Light reaching shadowed surfaces from the box's walls (fraction of direct).
  double ambient = 0.06;
  // Lens vignetting strength in [0, 1]: 0 none, 1 full cos^4 falloff.
  double vignetting = 0.5;
  // Cast the tool's shadow on the floor.
  bool shadows = true;
  // Supersample outline pixels (3×3).
  bool antialias = true;
  // Sensor noise, as standard deviations in fractions of full scale: read noise,
  // and shot noise at full scale (grows with the square root of the signal).
  double read_noise = 0.004;
  double shot_noise = 0.015;
  // Smear the tool over the exposure time (s).
  bool motion_blur = true;
  double exposure_time_s = 1.0 / 60.0;
  void Check() const;
};

// The black surround of a scope's image circle.
struct CircularField {
  bool enabled = false;
  double center_u_px = 0, center_v_px = 0;
  double radius_px = 0;
  double soft_px = 4.0;
};

// Where a scope sits and what it sees through.
struct CameraSetup {
  CameraModel model;
  Eigen::Matrix3d cam_from_world_R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d cam_from_world_t = Eigen::Vector3d::Zero();
  CircularField field;
  Eigen::Vector3d ToCam(const Eigen::Vector3d& p_world) const { return cam_from_world_R * p_world + cam_from_world_t; }
  bool InField(const cv::Point2d& px) const;
};

// Surface looks of one instrument (linear BGR albedos).
struct ToolAppearance {
  cv::Vec3f shaft_albedo{0.012f, 0.012f, 0.014f};
  float shaft_specular = 0.35f;
  float shaft_shininess = 28.0f;
  cv::Vec3f metal_albedo{0.42f, 0.42f, 0.45f};
  float metal_specular = 1.4f;
  float metal_shininess = 70.0f;
};

struct FrameRequest {
  bool tool_present = true;
  ToolPose pose;                 // mid-exposure: the ground truth
  ToolPose pose_exposure_start;  // for motion blur
  ToolPose pose_exposure_end;
  double gain = 1.0;     // exposure change (auto-exposure drift)
  uint64_t noise_seed = 0;
};

struct RenderedFrame {
  cv::Mat bgr;     // CV_8UC3
  cv::Mat labels;  // CV_8U: 0 background, 1 shaft, 2 head (pixel-centre sample)
};

class SceneRenderer {
 public:
  SceneRenderer(const CameraSetup& camera, const ToolGeometry& tool, const RenderOptions& options);

  // Fixes the floor for the following frames: a floor texture, or (when
  // user_image is not empty) a photograph of the scene from this scope that
  // replaces the floor's appearance; the floor plane still receives shadows.
  void SetBackground(const FloorTexture& texture, const cv::Mat& user_image_bgr8 = cv::Mat());

  RenderedFrame Render(const FrameRequest& request, const ToolAppearance& look) const;

  // Replaces the instrument for the following frames (a sequence's own head).
  void SetTool(const ToolGeometry& tool) { tool_ = tool; }

  // Moves the scope's light (camera frame, mm; RenderOptions::light_offset_mm
  // until then). Call it before SetBackground: the floor's lighting is
  // computed there.
  void SetLightOffset(const std::array<double, 3>& light_offset_in_cam_mm) {
    light_in_cam_ = Eigen::Vector3d(light_offset_in_cam_mm[0], light_offset_in_cam_mm[1], light_offset_in_cam_mm[2]);
  }

  const CameraSetup& camera() const { return cam_; }
  const cv::Mat& rays() const { return rays_; }

 private:
  cv::Vec3f ShadeTool(const ToolHit& hit, const Eigen::Vector3d& dir, const ToolAppearance& look) const;

  CameraSetup cam_;
  ToolGeometry tool_;
  RenderOptions o_;
  Eigen::Vector3d light_in_cam_;
  double light_power_ = 1.0;  // I0: floor at the scene centre ≈ albedo
  cv::Mat rays_;              // CV_32FC3 unit viewing rays (camera frame)
  cv::Mat optics_;            // CV_32F vignetting × image circle
  cv::Mat floor_t_;           // CV_32F ray length to the floor (0: none)
  cv::Mat floor_direct_, floor_ambient_;  // CV_32FC3 radiance without shadow
  cv::Vec3f env_colour_;      // average floor radiance, reflected by metal
  static constexpr int kShadowStep = 4;   // shadows at quarter resolution (they are soft)
};

// cam_from_world for a scope at `position_world` looking at `target_world`,
// image "down" toward world -z, then rolled about the view axis by roll_deg.
void LookAt(const Eigen::Vector3d& position_world, const Eigen::Vector3d& target_world, double roll_deg,
            Eigen::Matrix3d* R, Eigen::Vector3d* t);

}  // namespace lapose
