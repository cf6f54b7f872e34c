#include "exe/commands.h"

#include "exe/cli.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "lapose/annotate/annotate.h"
#include "lapose/calibrate/calibrate.h"
#include "lapose/dataset/dataset.h"
#include "lapose/eval/evaluation.h"
#include "lapose/synth/generator.h"
#include "lapose/util/config.h"
#include "lapose/util/error.h"
#include "lapose/util/stats.h"
#include "lapose/tracker/frame_source.h"

namespace lapose {
namespace {

std::atomic<bool>& g_cancel = CancelFlag();
void OnSignal(int) { g_cancel = true; }

GeneratorOptions LoadGeneratorOptions(const std::string& config) {
  GeneratorOptions o;
  if (!config.empty()) o.UpdateFromJson(LoadConfigFile(config), "config '" + config + "'");
  return o;
}

void PrintReport(const GenerateReport& r, const std::string& out) {
  std::printf("%s: %d frames, %d images in %.1f s (%.2f images/s), %.1f MB\n", out.c_str(), r.frames, r.images,
              r.seconds, r.images_per_s, r.bytes / 1e6);
}

}  // namespace

int RunGenerate(int argc, char** argv) {
  CLI::App app("Render a synthetic box-trainer dataset with exact 3D ground truth (docs/dataset-format.md).",
               "lapose generate");
  std::string out, config, background_dir, print_config;
  int frames = -1, width = -1, height = -1, seq = -1;
  long long seed = -1;
  bool overwrite = false, quiet = false, video = false, png = false;
  app.add_option("--out", out, "output dataset folder");
  app.add_option("--frames", frames, "time steps (each rendered by every scope)");
  app.add_option("--seed", seed, "random seed (same seed and options: identical dataset)");
  app.add_option("--config", config, "YAML or JSON file overriding the defaults")->check(CLI::ExistingFile);
  app.add_option("--print-config", print_config, "print the effective options as yaml or json and exit")
      ->expected(0, 1)
      ->default_str("yaml");
  app.add_option("--background-dir", background_dir, "folder of user background images (adds user_images)");
  app.add_option("--width", width, "image width (px)");
  app.add_option("--height", height, "image height (px)");
  app.add_option("--sequence-frames", seq, "frames per sequence (one path and background each)");
  app.add_flag("--video", video, "also write one MP4 per scope");
  app.add_flag("--png", png, "write PNG frames instead of JPEG");
  app.add_flag("--overwrite", overwrite, "replace the contents of a non-empty output folder");
  app.add_flag("--quiet", quiet, "no progress line");
  bool exit_now;
  const int rc = ParseOrExit(app, argc, argv, &exit_now);
  if (exit_now) return rc;
  GeneratorOptions o = LoadGeneratorOptions(config);
  if (frames >= 0) o.frames = frames;
  if (seed >= 0) o.seed = static_cast<uint64_t>(seed);
  if (width > 0) o.image_width = width;
  if (height > 0) o.image_height = height;
  if (seq > 0) o.sequence_frames = seq;
  if (video) o.output.write_video = true;
  if (png) o.output.image_format = "png";
  if (!background_dir.empty()) {
    o.appearance.background_dir = background_dir;
    if (std::find(o.appearance.backgrounds.begin(), o.appearance.backgrounds.end(), "user_images") ==
        o.appearance.backgrounds.end())
      o.appearance.backgrounds.push_back("user_images");
  }
  if (app.count("--print-config")) {
    o.Check();
    if (print_config == "json")
      std::cout << o.ToJson().dump(2) << "\n";
    else
      std::cout << "# lapose generate options (lapose " << LAPOSE_VERSION << ")\n" << ToYaml(o.ToJson());
    return 0;
  }
  if (out.empty()) throw InputError("--out DIR is required (the dataset folder to write)");
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  const GenerateReport r = GenerateDataset(o, out, overwrite, !quiet, &g_cancel);
  if (!r.complete) {
    std::fprintf(stderr, "lapose generate: interrupted after %d images; '%s' has no manifest.json and is incomplete\n",
                 r.images, out.c_str());
    return 130;
  }
  PrintReport(r, out);
  return 0;
}

}  // namespace lapose

namespace lapose {

int RunCalibrate(int argc, char** argv) {
  CLI::App app("Scope intrinsics from chessboard images or a video (OpenCV calibration), written as OpenCV YAML.",
               "lapose calibrate");
  std::string input, out, board = "9x6";
  CalibrateOptions o;
  app.add_option("--input", input, "folder of chessboard images, or a video")->required();
  app.add_option("--out", out, "calibration YAML to write")->required();
  app.add_option("--board", board, "inner corners, COLSxROWS")->capture_default_str();
  app.add_option("--square-mm", o.square_mm, "square size (mm)")->capture_default_str();
  app.add_option("--max-views", o.max_views, "most frames taken from a video")->capture_default_str();
  app.add_option("--distortion-coefficients", o.distortion_coefficients, "5, or 8 (rational model)")->capture_default_str();
  bool exit_now;
  const int rc = ParseOrExit(app, argc, argv, &exit_now);
  if (exit_now) return rc;
  if (std::sscanf(board.c_str(), "%dx%d", &o.board_cols, &o.board_rows) != 2)
    throw InputError("--board must look like 9x6 (inner corners, columns x rows), not '" + board + "'");
  const auto views = LoadCalibrationViews(input, o);
  std::fprintf(stderr, "calibrate: %zu views from %s\n", views.size(), input.c_str());
  const CalibrationResult r = Calibrate(views, o);
  r.camera.Save(out);
  std::printf("board found in %zu of %d views\nfx %.2f  fy %.2f  cx %.2f  cy %.2f px\nreprojection RMS %.3f px\n",
              r.views_used.size(), r.views_tried, r.camera.fx(), r.camera.fy(), r.camera.cx(), r.camera.cy(), r.rms_px);
  for (size_t i = 0; i < r.views_used.size(); ++i)
    std::printf("  %-24s %.3f px\n", r.views_used[i].c_str(), r.view_rms_px[i]);
  std::printf("wrote %s\n", out.c_str());
  return 0;
}

int RunAnnotate(int argc, char** argv) {
  CLI::App app("Labels and ground truth for real box-trainer video from per-frame tool poses (marker, robot, EM).",
               "lapose annotate");
  AnnotateOptions o;
  app.add_option("--input", o.input, "video file or frame folder")->required();
  app.add_option("--poses", o.poses_csv, "CSV: frame,tip_x_mm,tip_y_mm,tip_z_mm,axis_x,axis_y,axis_z[,jaw_opening_deg]")->required();
  app.add_option("--camera", o.camera_yaml, "OpenCV calibration YAML of the scope")->required();
  app.add_option("--out", o.out_dir, "dataset folder to write")->required();
  app.add_option("--shaft-radius-mm", o.shaft_radius_mm, "shaft radius (mm)")->capture_default_str();
  app.add_option("--point-spacing-mm", o.point_spacing_mm, "spacing of the five shaft points (mm)")->capture_default_str();
  app.add_flag("--overwrite", o.overwrite, "replace a non-empty output folder");
  bool exit_now;
  const int rc = ParseOrExit(app, argc, argv, &exit_now);
  if (exit_now) return rc;
  const AnnotateReport r = Annotate(o);
  std::printf("%d frames read, %d labelled, %d without a pose; dataset in %s\n", r.frames_read, r.frames_labelled,
              r.frames_without_pose, o.out_dir.c_str());
  return 0;
}

}  // namespace lapose

namespace lapose {

int RunEval(int argc, char** argv) {
  CLI::App app("Run contour, edge, tip and pose modules over a dataset with ground truth; write per_frame.csv and "
               "summary.json (and the paper's Table 1 sweep with --sweep).",
               "lapose eval");
  std::string data, out, contour = "canny_chroma", impl = "map";
  EvalOptions e;
  GeometryPipelineOptions p;
  bool sweep = false, no_refine = false, quiet = false;
  app.add_option("--data", data, "dataset folder (lapose generate / annotate)")->required();
  app.add_option("--out", out, "output folder")->required();
  app.add_option("--detector", e.detector,
                 "where the five points come from: oracle (ground truth + noise), model (the shipped "
                 "models/lapose-detector.onnx) or PATH.onnx")
      ->capture_default_str();
  AddDetectorFormatFlags(app, &e.detector_options);
  AddRefinerFlags(app, &e.detector_options);
  AddDetectorInputFlag(app, &e.detector_options);
  AddOrientFlag(app, &e.detector_options);
  AddOffsetsFlag(app, &e.detector_options);
  app.add_option("--confidence-threshold", e.detector_options.confidence_threshold,
                 "minimum point confidence (0: the model's own default)")
      ->capture_default_str();
  app.add_option("--detector-threads", e.detector_options.threads, "OpenCV threads for inference (0: OpenCV's default)")
      ->capture_default_str();
  app.add_option("--oracle-noise-px", e.oracle_noise_px, "oracle: Gaussian noise on each point (px)")->capture_default_str();
  app.add_option("--oracle-dropout", e.oracle_dropout, "oracle: probability of dropping each of points 3-5")->capture_default_str();
  app.add_option("--seed", e.seed, "oracle noise seed")->capture_default_str();
  app.add_option("--max-frames", e.max_frames, "evaluate at most N frames, spread over the dataset (0: all)")->capture_default_str();
  app.add_option("--min-working-width", e.min_working_width_px,
                 "scopes narrower than this (px) are evaluated upscaled to it, as lapose track runs them (pixel "
                 "errors then in working pixels); 0: never")
      ->capture_default_str();
  app.add_option("--camera", e.camera, "only this scope (-1: all)")->capture_default_str();
  app.add_option("--debug-error-mm", e.debug_error_mm,
                 "write DIR/debug/FRAME_CAMERA.jpg (contour edges, true and estimated edge lines) for frames whose tip "
                 "is off by more than this or has no pose (mm; 0: none)")
      ->capture_default_str();
  app.add_option("--debug-max-frames", e.debug_max_frames, "at most this many debug pictures")->capture_default_str();
  app.add_flag("--incision-whole-run", e.incision_whole_run,
               "offline: learn each scope's incision from all its frames first, then fuse every frame with it "
               "(default: from the earlier frames only, as a live run)");
  AddDepthSmoothingFlags(app, &e.depth_smoothing);
  AddEdgeRefinerFlags(app, &p.edge_refiner);
  AddTipFlags(app, &p.tip);
  AddReflectRetryFlag(app, &p.reflect_retry);
  app.add_option("--contour", contour,
                 "canny_paper, canny_fast, canny_chroma, segmentation (the learned detector's shaft mask) or mask "
                 "(the dataset's shaft masks: a perfect segmentation)")
      ->capture_default_str();
  app.add_option("--edges", impl, "Algorithm 1 implementation: literal, fast (bit-identical) or map (approximate, fastest)")->capture_default_str();
  app.add_option("--theta-rotate-deg", p.edges.theta_rotate_deg, "θ_rotate (deg)")->capture_default_str();
  app.add_option("--theta-step-deg", p.edges.theta_rotate_step_deg, "θ_rotate-step (deg)")->capture_default_str();
  app.add_option("--lambda-shift-px", p.edges.lambda_shift_px, "λ_shift (px)")->capture_default_str();
  app.add_option("--lambda-step-px", p.edges.lambda_shift_step_px, "λ_shift-step (px)")->capture_default_str();
  app.add_option("--edge-min-score", p.edges.min_score,
                 "a side whose best segment scores below this has no edge (fraction of full edge intensity)")
      ->capture_default_str();
  app.add_option("--shaft-radius-mm", p.pose.shaft_radius_mm, "shaft radius (mm)")->capture_default_str();
  app.add_flag("--no-refine", no_refine, "skip the sub-pixel edge refinement (the paper's lines as they are)");
  bool paper_edges = false, no_pairing = false, no_mirror = false;
  app.add_flag("--no-pairing", no_pairing, "choose each side's edge on its own (no symmetric pairing)");
  app.add_flag("--no-mirror", no_mirror, "no mirror rule for a weak side");
  app.add_flag("--paper-edges", paper_edges, "Algorithm 1 exactly as the paper: no pairing, no mirror rule, no refinement");
  app.add_option("--max-point-residual-px", p.max_point_residual_px,
                 "refuse poses that reproject the shaft points worse than this RMS (px; 0: keep all)")
      ->capture_default_str();
  app.add_option("--mirror-retry-residual-px", p.mirror_retry_residual_px,
                 "when the best pair reprojects the points worse than this (px), also try each side with its mirror "
                 "image about the points' line (needs the point spacing; 0: off)")
      ->capture_default_str();
  app.add_option("--fuse-points-sigma-px", p.fuse_points_sigma_px,
                 "fit the pose to edges and points together, the points' uncertainty (px; needs the point spacing; "
                 "0: edges alone)")
      ->capture_default_str();
  app.add_option("--fuse-edges-sigma-px", p.fuse_edges_sigma_px, "the edge lines' uncertainty in that fit (px)")
      ->capture_default_str();
  app.add_option("--fuse-junction-sigma-px", p.fuse_junction_sigma_px,
                 "the junction's uncertainty along the shaft in that fit (px)")
      ->capture_default_str();
  app.add_option("--incision-sigma-deg", p.incision.prior_sigma_deg,
                 "fuse the direction toward the incision point, learned from earlier frames' poses, with this "
                 "uncertainty (deg; 0: off)")
      ->capture_default_str();
  app.add_option("--incision-min-frames", p.incision.min_frames,
                 "poses the incision estimator needs before its prior applies")
      ->capture_default_str();
  app.add_option("--incision-plane-weight", p.incision.plane_weight,
                 "weight of each pose's residual across its image line's plane against its tilt within it, in the "
                 "incision fit (1: every direction alike)")
      ->capture_default_str();
  app.add_option("--incision-tilt-exponent", p.incision.tilt_distance_exponent,
                 "in the incision fit, each pose's tilt residual as angle x (distance to the incision / 150 mm)^this "
                 "(0: angles, biased away from the camera; 1: distances, biased toward the tips)")
      ->capture_default_str();
  app.add_option("--incision-max-sigma-deg", p.incision.max_direction_sigma_deg,
                 "no incision prior while the direction it gives is more uncertain than this (deg)")
      ->capture_default_str();
  app.add_option("--mirror-asymmetry-px", p.mirror_asymmetry_px,
                 "without the point spacing: when the pair's midline strays this far from the points' line (px), "
                 "try mirrored sides, judged by the incision prior (0: off)")
      ->capture_default_str();
  app.add_option("--second-chance-asymmetry-px", p.second_chance_asymmetry_px,
                 "canny_chroma: also add faint brightness edges and search again when the pair's midline strays "
                 "this far from the points' line (px; 0: only when no pair is found)")
      ->capture_default_str();
  app.add_option("--ramp-foot-min-rise", p.edges.ramp_foot_min_rise,
                 "move a side that lies on its shadow's soft border to the border's foot when the profile falls "
                 "this much inward (grey levels; 0: off)")
      ->capture_default_str();
  app.add_option("--incision-pair-recheck-cost", p.incision_pair_recheck_cost,
                 "without the point spacing: when the pair fits the incision prior worse than this (the cost of "
                 "fusing them, a sum of squares in units of sigma), try the search's runner-up pairs and take the best "
                 "fit (0: off)")
      ->capture_default_str();
  app.add_option("--incision-pair-cost-ratio", p.incision_pair_cost_ratio,
                 "a runner-up pair must fit at most this fraction of the chosen pair's cost")
      ->capture_default_str();
  app.add_option("--max-pose-incision-cost", p.max_pose_incision_cost,
                 "without the point spacing: withhold a pose whose pair, after the recheck, still fits the incision "
                 "prior worse than this (the same cost; 0: off)")
      ->capture_default_str();
  app.add_option("--mirror-prior-margin-deg", p.mirror_prior_margin_deg,
                 "a mirrored pair must point at the incision better by this much (deg)")
      ->capture_default_str();
  app.add_option("--pair-base-asymmetry-weight", p.edges.pair_base_asymmetry_weight,
                 "pairing by symmetry: weight of the pair's asymmetry at its base end, about the points' line through "
                 "points 2-5, against its tip end's about point 1 (1: both alike)")
      ->capture_default_str();
  app.add_option("--mask-width-floor", p.mask_width_floor,
                 "without the point spacing: refuse edge pairs narrower than this fraction of the learned mask's width "
                 "(0: off)")
      ->capture_default_str();
  app.add_option("--width-floor-mask-fallback", p.width_floor_mask_fallback,
                 "when no edge pair is as wide as the floor (the points' spacing, or the mask) asks, search once more "
                 "with the floor at this fraction of the learned mask's width (0: off)")
      ->capture_default_str();
  app.add_option("--faint-edges-min-score", p.faint_edges_min_score,
                 "when a side's edges score under --edge-min-score after every other search, search once more "
                 "accepting sides that score this (0: off)")
      ->capture_default_str();
  app.add_option("--segmentation-band-px", p.contour.segmentation_band_px,
                 "segmentation contour: keep image edges this close to the learned outline (0: the outline alone)")
      ->capture_default_str();
  bool no_spacing = false, use_spacing = false;
  app.add_flag("--no-point-spacing", no_spacing,
               "do not use the points' axial spacing (width bound, pair choice by reprojection)");
  app.add_flag("--use-point-spacing", use_spacing, "use it even with a learned detector (off by default there)");
  app.add_flag("--sweep", sweep, "the paper's Table 1: λ_shift-step × θ_rotate-step × contour variant");
  app.add_flag("--quiet", quiet, "no progress line");
  bool exit_now;
  const int rc = ParseOrExit(app, argc, argv, &exit_now);
  if (exit_now) return rc;
  // A flag that the chosen point source never reads would otherwise be
  // ignored without a word, and the run's figures taken for what was asked.
  {
    const bool oracle = e.detector == "oracle";
    const std::vector<std::string> unread =
        oracle ? std::vector<std::string>{"--detector-format", "--yolo-input", "--yolo-point-spacing-mm", "--refiner",
                                          "--refiner-views", "--detector-views", "--detector-recheck-jump",
                                          "--detector-input", "--orient-min-contrast", "--detector-offsets",
                                          "--confidence-threshold", "--detector-threads"}
               : std::vector<std::string>{"--oracle-noise-px", "--oracle-dropout", "--seed"};
    std::string given;
    for (const std::string& flag : unread)
      if (app.count(flag)) given += (given.empty() ? "" : ", ") + flag;
    if (!given.empty())
      throw InputError(given + (oracle ? " set the learned detector, but --detector is oracle (the ground truth plus "
                                         "noise): give --detector model or PATH.onnx, or drop them"
                                       : " set the oracle's points, but --detector is " + e.detector +
                                             ": drop them, or give --detector oracle"));
  }
  // A learned detector: its points 2-5 are not at their true axial
  // distances (models/README.md), so their spacing is not used by default.
  if (e.detector != "oracle" && !app.count("--use-point-spacing")) p.use_point_spacing = false;
  p.contour.variant = ParseContourVariant(contour);
  if (impl != "fast" && impl != "literal" && impl != "map") throw InputError("--edges must be 'literal', 'fast' or 'map'");
  p.edges.impl = impl == "fast" ? EdgeSearchImpl::kFast : impl == "map" ? EdgeSearchImpl::kMap : EdgeSearchImpl::kLiteral;
  p.edges.subpixel_refine = !no_refine && !paper_edges;
  const std::string edge_refiner = p.edge_refiner.model;
  p.ApplyContourDefaults();
  if (app.count("--edge-refiner")) p.edge_refiner.model = edge_refiner;  // asked for, even on a mask outline
  else if (paper_edges) p.edge_refiner.model = "none";
  ApplyEdgeRefinerFlags(app, &p.edge_refiner);
  // On a clean outline a finer tilt step pays (benchmark: orientation 1.5° at
  // 0.5°, 0.65° at 0.1°); on cluttered Canny edges it only finds more clutter.
  if (p.contour.variant == ContourVariant::kMask && !app.count("--theta-step-deg")) p.edges.theta_rotate_step_deg = 0.1;
  if (no_pairing) p.edges.pair_by_symmetry = false;
  if (no_spacing) p.use_point_spacing = false;
  if (use_spacing) p.use_point_spacing = true;
  if (no_mirror) p.edges.weak_side_ratio = 0;
  if (paper_edges) {
    p.edges.pair_by_symmetry = false;
    p.edges.weak_side_ratio = 0;
    p.edges.ramp_foot_min_rise = 0;
    p.edges.polarity_filter = false;
  }
  p.contour.roi_margin_px = std::max(p.contour.roi_margin_px, p.edges.lambda_shift_px + 15);
  const Dataset ds = Dataset::Open(data);
  if (ds.manifest().contains("shaft_radius_mm") && !app.count("--shaft-radius-mm"))
    p.pose.shaft_radius_mm = ds.manifest()["shaft_radius_mm"].get<double>();
  if (sweep) {
    Sweep(ds, e, p, out, !quiet);
    std::ifstream md((std::filesystem::path(out) / "sweep.md").string());
    std::cout << md.rdbuf();
    return 0;
  }
  const Json s = Evaluate(ds, e, p, out, !quiet);
  std::cout << FormatSummary(s) << "wrote " << out << "/per_frame.csv and summary.json\n";
  return 0;
}

}  // namespace lapose

namespace lapose {

int RunDetect(int argc, char** argv) {
  CLI::App app("Run the pixel detector (module 1) over a dataset or an image folder and write the five points per frame "
               "as CSV (frame,image,p1_u,p1_v,p1_conf,...,p5_conf; absent points have confidence 0).",
               "lapose detect");
  std::string input, out;
  DetectorOptions d;
  int max_frames = 0;
  bool quiet = false;
  app.add_option("--input", input, "a lapose dataset folder or a folder of .png/.jpg frames")->required();
  app.add_option("--out", out, "output CSV file")->required();
  app.add_option("--detector", d.model, "model: 'model' (the shipped one) or PATH.onnx")->capture_default_str();
  AddDetectorFormatFlags(app, &d);
  AddRefinerFlags(app, &d);
  AddDetectorInputFlag(app, &d);
  AddOrientFlag(app, &d);
  AddOffsetsFlag(app, &d);
  app.add_option("--confidence-threshold", d.confidence_threshold, "minimum point confidence (0: the model's default)")
      ->capture_default_str();
  app.add_option("--detector-threads", d.threads, "OpenCV threads (0: OpenCV's default)")->capture_default_str();
  app.add_option("--max-frames", max_frames, "at most N frames (0: all)")->capture_default_str();
  app.add_option("--max-instruments", d.max_instruments,
                 "instruments looked for; 1 = each heatmap's arg-max, the decoding PyTorch validates (train/parity.py)")
      ->capture_default_str();
  int dataset_camera = 0;
  app.add_option("--dataset-camera", dataset_camera, "scope of a dataset input")->capture_default_str();
  app.add_flag("--quiet", quiet, "no progress line");
  bool exit_now;
  const int rc = ParseOrExit(app, argc, argv, &exit_now);
  if (exit_now) return rc;
  d.compute_mask = false;
  if (!std::filesystem::is_directory(input))
    throw InputError("--input '" + input + "': not a folder (a dataset or a folder of frames)");
  auto source = OpenFrameSource(input, dataset_camera);  // unreadable frames are skipped and counted
  auto detector = MakePixelDetector(d);
  if (!quiet) std::cerr << "detect: " << detector->Describe() << " on " << source->Describe() << "\n";
  std::ostringstream csv;
  csv << "frame,image";
  for (int k = 1; k <= 5; ++k) csv << ",p" << k << "_u,p" << k << "_v,p" << k << "_conf";
  csv << ",detect_ms\n";
  csv.precision(10);
  std::vector<double> ms;
  std::signal(SIGINT, OnSignal);
  SourceFrame f;
  int64_t n = 0;
  while (!g_cancel && (max_frames <= 0 || n < max_frames) && source->Read(&f)) {
    const auto t0 = std::chrono::steady_clock::now();
    const PixelDetection det = detector->Detect(f.bgr);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    csv << n++ << ',' << f.name;
    for (const auto& p : det.points) csv << ',' << p.px.x << ',' << p.px.y << ',' << (p.present ? p.confidence : 0.0);
    csv << ',' << ms.back() << '\n';
    if (!quiet && n % 20 == 0) std::cerr << "\rdetect " << n << " frames" << std::flush;
  }
  if (!quiet) std::cerr << "\n";
  if (source->unreadable_frames() > 0)
    std::cerr << "detect: skipped " << source->unreadable_frames() << " unreadable frames\n";
  WriteFileAtomically(out, csv.str());
  if (!quiet) {
    std::cerr << "detect: " << ms.size() << " frames, median " << Median(ms) << " ms per frame";
    if (detector->rechecked_frames() > 0) std::cerr << ", " << detector->rechecked_frames() << " rechecked (a jump of point 1)";
    std::cerr << " -> " << out << "\n";
  }
  return g_cancel ? 130 : 0;
}

}  // namespace lapose
