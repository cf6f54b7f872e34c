// Shared by the command files: flag parsing with our exit codes, and the
// Ctrl-C flag that long commands poll.
#pragma once

#include <CLI/CLI.hpp>
#include <atomic>
#include <csignal>
#include <vector>

#include "lapose/edge_detection/edge_refiner.h"
#include "lapose/pixel_detection/pixel_detection.h"
#include "lapose/pose_estimation/depth_smoothing.h"
#include "lapose/tip_detection/tip_detection.h"

namespace lapose {

// CLI11 prints its own message for bad flags; map to our exit codes.
inline int ParseOrExit(CLI::App& app, int argc, char** argv, bool* exit_now) {
  *exit_now = false;
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    *exit_now = true;
    return app.exit(e);
  }
  return 0;
}

// --smooth-depth-s and --smooth-depth-max-step-mm (DepthSmoothingOptions),
// for `lapose track` and `lapose eval` alike.
inline void AddDepthSmoothingFlags(CLI::App& app, DepthSmoothingOptions* o) {
  app.add_option("--smooth-depth-s", o->half_window_s,
                 "average each pose's depth along its camera ray over +- this many seconds (0.2 s: 5 frames at "
                 "10 fps, 13 at 30 fps; 0: off); each output waits for the frames after it: live, a delay of that much")
      ->capture_default_str();
  app.add_option("--smooth-depth-max-step-mm", o->max_step_mm,
                 "a neighbour farther than this from the next one inward ends the smoothing window on its side (mm)")
      ->capture_default_str();
}

// --detector-input W H: the heatmap network's input size (DetectorOptions).
inline void AddDetectorInputFlag(CLI::App& app, DetectorOptions* d) {
  app.add_option_function<std::vector<int>>(
         "--detector-input",
         [d](const std::vector<int>& v) {
           d->input_width = v[0];
           d->input_height = v[1];
         },
         "run the heatmap network at W H px (multiples of 16) instead of its own input size")
      ->expected(2);
}

// --detector-format and what a YOLO-style model cannot say about itself (it
// carries no lapose metadata): its input size and the points' spacing.
inline void AddDetectorFormatFlags(CLI::App& app, DetectorOptions* d) {
  app.add_option("--detector-format", d->format, "auto, heatmap (lapose) or yolo")->capture_default_str();
  app.add_option_function<std::vector<int>>(
         "--yolo-input",
         [d](const std::vector<int>& v) {
           d->yolo_input_width = v[0];
           d->yolo_input_height = v[1];
         },
         "a YOLO-style model's input W H (px, multiples of 32; default 640 640), as it was trained")
      ->expected(2);
  app.add_option("--yolo-point-spacing-mm", d->yolo_point_spacing_mm,
                 "a YOLO-style model's spacing of points 1-5 along the shaft (mm), as its labels were made")
      ->capture_default_str();
}

// --refiner, --refiner-views and --detector-views (DetectorOptions).
inline void AddRefinerFlags(CLI::App& app, DetectorOptions* d) {
  app.add_option("--refiner", d->refiner, "point-1 refiner: model (the shipped models/lapose-refiner.onnx), none, or PATH.onnx")
      ->capture_default_str();
  app.add_option("--refiner-views", d->refiner_views,
                 "views of the refiner's crop averaged: 1, 2, 4 or 8 (flips, then transposes; each costs one refiner run)")
      ->capture_default_str();
  app.add_option("--detector-views", d->detector_views,
                 "views of the frame the heatmap detector averages its tip and mask over: 1, 2 or 4 (as is, flipped "
                 "up-down, left-right, both; each costs one network run, about 5 ms; 2 still tracks live at 30 fps "
                 "here)")
      ->capture_default_str();
  app.add_option("--detector-recheck-jump", d->recheck_jump_fraction,
                 "with one view: a point 1 farther than this fraction of the frame's width from the last frame's is "
                 "looked at again with the up-down view too (one network run more on that frame; 0: off)")
      ->capture_default_str();
}

// --edge-refiner (EdgeRefinerOptions), for `lapose track`, `lapose eval`
// and `lapose bench` alike.
inline void AddEdgeRefinerFlags(CLI::App& app, EdgeRefinerOptions* o) {
  app.add_option("--edge-refiner", o->model,
                 "learned edge refiner, which places each side of the edge pair on the shaft's silhouette: model (the "
                 "shipped models/lapose-edge-refiner.onnx), none, or PATH.onnx")
      ->capture_default_str();
  app.add_option("--edge-refiner-small", o->small_frame_model,
                 "the edge refiner for frames upscaled --edge-refiner-small-min-upscale times or more to the working "
                 "width: model (the shipped models/lapose-edge-refiner-small.onnx), none (--edge-refiner on every "
                 "frame), or PATH.onnx; an --edge-refiner PATH.onnx given alone applies to every frame")
      ->capture_default_str();
  app.add_option("--edge-refiner-small-min-upscale", o->small_frame_min_upscale,
                 "frames upscaled this many times or more (the working width over the frame's width) get "
                 "--edge-refiner-small")
      ->capture_default_str();
  app.add_option("--edge-refiner-passes", o->passes,
                 "look again at a side that the edge refiner moved more than --edge-refiner-repeat-move-px, up to "
                 "this many passes in all")
      ->capture_default_str();
  app.add_option("--edge-refiner-repeat-move-px", o->repeat_move_px,
                 "a side the edge refiner moved more than this (px, at either end) is looked at again (0: always)")
      ->capture_default_str();
  app.add_option("--edge-refiner-strips", o->strips_per_side,
                 "strips the edge refiner looks at per side, spread from behind the head to the side's far end or "
                 "--edge-refiner-max-span-widths")
      ->capture_default_str();
  app.add_option("--edge-refiner-max-span-widths", o->max_span_widths,
                 "the edge refiner's strips reach at most this many pair widths from the tip (far up the shaft the "
                 "refined pair comes out too narrow and tilts the axis; 0: to the side's far end)")
      ->capture_default_str();
  app.add_option("--edge-refiner-undistort", o->undistorted_fit,
                 "fit each side's line in the undistorted image (false: in the distorted frame, where a straight "
                 "edge is a curve)")
      ->capture_default_str();
  app.add_option("--edge-refiner-max-move-px", o->max_move_px,
                 "a side the edge refiner would move farther than this (px, at either end) stays where it was")
      ->capture_default_str();
}

// After parsing: an --edge-refiner PATH.onnx given without
// --edge-refiner-small applies to every frame.
inline void ApplyEdgeRefinerFlags(const CLI::App& app, EdgeRefinerOptions* o) {
  if (app.count("--edge-refiner") && !app.count("--edge-refiner-small")) o->NamedWithoutSmallFrameModel();
}

inline void AddReflectRetryFlag(CLI::App& app, bool* reflect_retry) {
  app.add_option("--reflect-retry", *reflect_retry,
                 "when the tip stage finds no shaft/head junction, run the geometry again with points 2-5 folded "
                 "through point 1 onto its other side (the detector's direction taken as wrong)")
      ->capture_default_str();
}

inline void AddTipFlags(CLI::App& app, TipDetectionOptions* o) {
  app.add_option("--tip-rim-fit", o->rim_fit,
                 "place the junction by fitting the rim's arc across the shaft in linear light (false: the median "
                 "profile's steepest step, 1-1.5 px toward the handle)")
      ->capture_default_str();
  app.add_option("--tip-gamma", o->rim_gamma, "the video's encoding gamma for the rim fit (1: none)")->capture_default_str();
}

inline void AddOrientFlag(CLI::App& app, DetectorOptions* d) {
  app.add_option("--orient-min-contrast", d->orient_min_contrast,
                 "reflect points 2-5 through point 1 when their side of the tip is brighter than the other by this many "
                 "grey levels (the shaft is the dark side; 0: off)")
      ->capture_default_str();
}

inline void AddOffsetsFlag(CLI::App& app, DetectorOptions* d) {
  app.add_option("--detector-offsets", d->use_offsets,
                 "points 2-5 from the model's offset output, read at point 1, where it has one (false: each at its "
                 "own heatmap's peak)")
      ->capture_default_str();
}

inline std::atomic<bool>& CancelFlag() {
  static std::atomic<bool> flag{false};
  return flag;
}

// SIGINT/SIGTERM set CancelFlag(); the command finishes cleanly.
inline void InstallCancelHandler() {
  auto handler = [](int) { CancelFlag() = true; };
  std::signal(SIGINT, handler);
  std::signal(SIGTERM, handler);
}

}  // namespace lapose
