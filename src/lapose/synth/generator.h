// `lapose generate`: a synthetic box-trainer dataset with exact ground truth,
// standing in for the reference paper's robot-and-marker rig (Sec. III-B1).
//
// The motion is split into sequences; each sequence draws a path, a phantom,
// the tool's look and an exposure from the seed; every scope renders every
// frame of the same motion. Same options and seed -> byte-identical output.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "lapose/camera/camera.h"
#include "lapose/dataset/dataset.h"
#include "lapose/synth/motion.h"
#include "lapose/synth/renderer.h"
#include "lapose/synth/tool_model.h"
#include "lapose/util/config.h"

namespace lapose {

struct ScopeOptions {
  // Placement around the tip cube's centre: azimuth about world z from +x
  // (deg), elevation above the horizontal (deg), distance (mm), roll of the
  // image about the view axis (deg), and an offset of the look-at point (mm).
  double azimuth_deg = -90.0;
  double elevation_deg = 55.0;
  double distance_mm = 105.0;
  double roll_deg = 0.0;
  std::array<double, 3> look_at_offset_mm = {0.0, 0.0, 0.0};
  // Intrinsics: horizontal field of view (deg) with the principal point at the
  // image centre and these OpenCV distortion coefficients, unless
  // `calibration_file` names an OpenCV calibration YAML to use instead.
  double hfov_deg = 70.0;
  std::vector<double> distortion = {};
  std::string calibration_file;
  // Black surround outside the image circle: probability per dataset that this
  // scope has one, and its radius as a fraction of half the image width.
  double circular_field_probability = 0.5;
  double circular_field_radius = 1.02;
};

struct GeneratorOptions {
  // Time steps; every scope renders each, so images = frames × scopes.
  int frames = 300;
  uint64_t seed = 1;
  // Frames per sequence (each sequence: one path, one background).
  int sequence_frames = 150;
  double fps = 30.0;
  int image_width = 1920;
  int image_height = 1080;
  std::vector<ScopeOptions> scopes;  // default: three viewpoints
  ToolGeometryOptions tool;
  WorkspaceOptions workspace;
  MotionOptions motion;
  RenderOptions render;
  struct Appearance {
    // Kinds drawn per sequence: suturing_pad, cholecystectomy, abdomen,
    // plain_screen, user_images (needs background_dir).
    std::vector<std::string> backgrounds = {"suturing_pad", "cholecystectomy", "abdomen", "plain_screen"};
    std::string background_dir;
    // Paths drawn per sequence: circle, sinusoid, spiral, waypoints, reach_grasp.
    std::vector<std::string> paths = {"circle", "sinusoid", "spiral", "waypoints", "reach_grasp"};
    // "random": each sequence draws its background and path; "grid": sequence
    // s takes backgrounds[s % B] and paths[(s / B) % P], so B×P sequences cover
    // every combination once (the paper's 3 backgrounds × 3 paths layout).
    std::string schedule = "random";
    // Relative standard deviation of the exposure between sequences and its
    // slow drift within one (auto-exposure).
    double exposure_jitter = 0.15;
    double exposure_drift = 0.03;
    // Probability that a sequence has no instrument at all (detector negatives).
    double tool_absent_probability = 0.0;
    // How far each sequence's instrument departs from `tool` and the default
    // finish, in [0, 1]. 0: the configured head on every sequence (shaft and
    // metal albedos still drawn in a narrow range). 1: each sequence draws its
    // own head (jaws 0.6-1.9x, clevis 0.7-1.8x, ring 0.5-2x the configured
    // lengths, their radius ratios ±0.1) and finish (shaft albedo up to 4x
    // brighter and up to 2x shinier, metal 0.2-0.8), the spread of graspers,
    // dissectors and scissors a box trainer meets; values in between scale the
    // ranges. The shaft radius, the ground truth's geometry, stays fixed.
    // Drawn from a stream of its own, so the poses and the rest of the
    // dataset are those of the same seed at 0.
    double instrument_variety = 0.0;
    // Each sequence's scope light moved off render.light_offset_mm by up to
    // this much (mm), uniformly over the disc across the optical axis (the
    // offset along it kept). Why: which side of a shaft is lit, and how its
    // rims shade, follows where the light sits, and real scopes put it in
    // many places (a ring of fibres about the lens, one or two ports, a
    // webcam's LEDs); a model trained under one light placement learns that
    // placement (models/README.md). 0: the configured light on every frame.
    // Drawn from a stream of its own, as instrument_variety.
    double light_offset_jitter_mm = 0.0;
  } appearance;
  struct Output {
    // "jpg" (compressed, like scope video) or "png".
    std::string image_format = "jpg";
    int jpeg_quality = 90;
    bool write_masks = true;
    bool write_yolo = true;
    // Also write one MP4 per scope (OpenCV/FFmpeg, mp4v).
    bool write_video = false;
    // Spacing of the five shaft points along the axis (mm).
    double point_spacing_mm = 10.0;
    // YOLO box: reaches this many pixels beyond the tip point.
    double yolo_margin_px = 12.0;
  } output;

  GeneratorOptions();
  void Check() const;
  Json ToJson() const;
  // Overrides fields present in `j`; refuses unknown keys.
  void UpdateFromJson(const Json& j, const std::string& where);
};

// The tool's pose in a scope's camera frame.
ToolPose ToolPoseInCam(const CameraSetup& camera, const ToolStateWorld& state);

// Camera setups (intrinsics, placement, circular field) of the dataset.
std::vector<CameraSetup> MakeCameraSetups(const GeneratorOptions& options);

// Ground truth for one pose seen by one camera. `labels` (0/1/2 per pixel) may
// be empty; then a point counts as present when it projects into the field.
GroundTruthRow MakeGroundTruth(const CameraSetup& camera, const ToolPose& pose, bool tool_present,
                               double shaft_radius_mm, double point_spacing_mm, const cv::Mat& labels);

struct GenerateReport {
  int frames = 0;
  int images = 0;
  double seconds = 0;
  double images_per_s = 0;
  uint64_t bytes = 0;
  bool complete = false;
};

// Writes the dataset to out_dir. Refuses a non-empty folder unless overwrite.
// Stops early, leaving no manifest (so the dataset reads as incomplete), when
// *cancel becomes true.
GenerateReport GenerateDataset(const GeneratorOptions& options, const std::string& out_dir, bool overwrite,
                               bool show_progress, const std::atomic<bool>* cancel = nullptr);

}  // namespace lapose
