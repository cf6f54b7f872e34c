// `lapose annotate`: the reference paper's real-data path (Sec. III-B1). A
// video or frame folder from a real box trainer, a per-frame tool pose from any
// tracker (marker, robot, EM sensor) and the scope's calibration in; the same
// dataset layout as `lapose generate` out (frames, YOLO labels, ground truth,
// manifest), so the same training and evaluation run on real data.
//
// Pose CSV (camera frame, mm): header with at least
//   frame, tip_x_mm, tip_y_mm, tip_z_mm, axis_x, axis_y, axis_z
// and optionally jaw_opening_deg. Axis points from the tip toward the handle.
// Frames without a pose row are skipped (counted in the report).
#pragma once

#include <map>
#include <string>

#include "lapose/synth/tool_model.h"

namespace lapose {

struct AnnotateOptions {
  std::string input;        // video file or image folder
  std::string poses_csv;
  std::string camera_yaml;
  std::string out_dir;
  double shaft_radius_mm = 2.5;
  double point_spacing_mm = 10.0;
  double yolo_margin_px = 12.0;
  bool overwrite = false;
  void Check() const;
};

struct AnnotateReport {
  int frames_read = 0;
  int frames_labelled = 0;
  int frames_without_pose = 0;
};

// frame -> pose; throws InputError with the line number on bad rows.
std::map<int, ToolPose> ReadPoseCsv(const std::string& path);

AnnotateReport Annotate(const AnnotateOptions& options);

}  // namespace lapose
