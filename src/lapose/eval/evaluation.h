// `lapose eval`: modules 2-5 over a dataset with ground truth, measured the
// way the reference paper's Table 1 is (per-axis and Euclidean tip error,
// orientation error, per-stage time), plus the paper's parameter sweep.
//
// The five points come from a learned detector (pixel_detection/) or from an
// oracle: the ground-truth points with Gaussian noise (oracle_noise_px) and
// random dropouts of points 3-5, which isolates modules 2-5. Frames are processed one after another on one thread
// (offline mode); per-stage times are wall-clock per frame.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "lapose/contour_detection/contour_detection.h"
#include "lapose/dataset/dataset.h"
#include "lapose/edge_detection/edge_detection.h"
#include "lapose/pixel_detection/pixel_detection.h"
#include "lapose/pose_estimation/depth_smoothing.h"
#include "lapose/pose_estimation/incision.h"
#include "lapose/edge_detection/edge_refiner.h"
#include "lapose/pose_estimation/pose_estimation.h"
#include "lapose/tip_detection/tip_detection.h"
#include "lapose/util/config.h"

namespace lapose {

struct GeometryPipelineOptions {
  // Beyond the paper: when the edge search offers several edge pairs, keep the
  // one whose pose best reprojects the detected shaft points at their known
  // spacing (a wrong width means a wrong depth, and so a wrong point spacing).
  bool choose_pair_by_points = true;
  // Refuse a pose whose reprojection of the shaft points is off by more than
  // this RMS (px): its edges were wrong, and no pose beats a made-up one.
  // 0 disables. Needs the point spacing.
  double max_point_residual_px = 0.0;
  // When even the best pair reprojects the points worse than this RMS (px),
  // one side is likely missing (a dark shaft against its own shadow has no
  // edge there): try each found side with its mirror image about the points'
  // line as the other (EdgeDetector::MirrorPairs), and keep the
  // pair that reprojects best. 0 disables. Needs the point spacing. (Oracle
  // points at σ = 2 px, benchmark / unseen-scope set mean depth error: off
  // 1.64 / 1.07 mm, 10 px 1.11 / 0.87, 6 px 1.07 / 0.83, 3 px 1.05 / 0.78;
  // a good pair reprojects them at about 2-3 px.)
  double mirror_retry_residual_px = 4.0;
  // Fit the final pose to the edges and the points at their spacing together
  // (FusePose): the points' uncertainty and the edge lines'
  // (px, both > 0 to fuse; 0 disables). Needs the point spacing. Oracle
  // points at σ = 2 px, mean depth / orientation error, benchmark (300
  // frames) and unseen-scope set: edges alone 1.02 mm 2.50° / 0.79 mm 2.40°;
  // edge σ 0.3 px 0.66 mm 2.09° / 0.49 mm 2.02°; 0.6 px 0.62 mm 1.83° /
  // 0.45 mm 1.78°; 1 px 0.59 mm 1.71° / 0.43 mm 1.70°; 2 px 0.60 mm 1.91°.
  double fuse_points_sigma_px = 2.0;
  double fuse_edges_sigma_px = 1.0;
  double fuse_junction_sigma_px = 1.0;
  // Use the points' known axial spacing (width bound, pair choice, residual
  // check). Off when the detector places points 2-5 on the midline but not
  // at their true distances along it (measured: docs/detector.md).
  bool use_point_spacing = true;
  // Without the spacing, a learned shaft mask bounds the width instead: edge
  // pairs narrower at their middle than this fraction of the mask's median
  // width are refused (EdgeDetector::Process; the mask also bleeds up to a
  // third wide on a dark floor; from a half-resolution map, it misses up to ~15 px of a
  // shaded side, so the bound is loose; the specular stripe is a third of
  // the shaft; on the unseen-scope test set 0.75 beat 0.6 and 0.85). 0 disables.
  double mask_width_floor = 0.75;
  // When no pair is as wide as the floor asks (the points' spacing, or the
  // mask_width_floor), after the brightness second chance too (which finds
  // the shaft's own faint edges first, where it can), the search runs once
  // more with the floor lowered to this fraction of the learned mask's
  // median width across the points (0: no second search). Why: that median
  // is taken along the points, and with the shaft pointed at the scope (a
  // new scope of the selection set, configs/detector-select.yaml: axis 20
  // deg off the view direction) the network spread points 2-5 about 5x too
  // far, onto the shaft's part near the scope, where it is far wider: the
  // mask measured 1.5-1.6x the pair's middle width, the 0.75 floor refused
  // the true pair, and 50 of 480 views got no pose (with this, all 50 get
  // one, median 0.36 mm). Half the mask still refuses the specular stripe
  // (about a third of the shaft).
  double width_floor_mask_fallback = 0.5;
  // When a side's edges are still too faint for edges.min_score after the
  // second chance and the floor's fallback (a dark shaft over dark, shadowed
  // tissue in soft, compressed video: its outline breaks into short pieces,
  // and the segments along it score 0.011-0.019), the search runs once more
  // accepting sides that score this much (0: off). Only frames that would
  // otherwise have no pose take this path, so a frame with a pose keeps it.
  double faint_edges_min_score = 0.01;
  // The incision-point prior (IncisionEstimator): fused into the pose with
  // the edges (and the points) once the caller's estimator has placed the
  // incision. RunGeometry itself keeps no state; eval and the tracker own
  // the estimator and feed it each frame's pose_without_prior.
  IncisionOptions incision;
  // Without the point spacing (learned points): when the chosen pair's
  // midline is this far from the points' line (px, mean of its ends) or the
  // pair gives no pose, try each side with its mirror image about that line,
  // and keep a mirrored pair whose axis points at the incision better by
  // mirror_prior_margin_deg. Needs the incision prior; 0 disables. A shadow's
  // border taken for a side that has no edge is not the shaft's silhouette:
  // its convergence, and so that pair's tilt, miss the incision by degrees.
  // Learned points, mean depth / orientation error: unseen-scope set off
  // 2.03 mm 2.24°, 3 px 1.72 mm 2.06°, 4 px 1.72 mm 2.05°, 6 px 2.06 mm
  // 2.17°; benchmark (900 frames) off 4.77 mm 3.03°, 3 px 2.44 mm 1.19°. The
  // margin (0.5, 1, 2°) changed nothing measurable. Re-measured with this
  // version's edges (replicate medians of run means; benchmark): off 3.18 mm
  // 2.39° (1.53 mm 1.47°); 1 px 1.89 mm 2.00° (1.62 mm 1.67°); 1.5 px 1.88 mm
  // 1.92° (1.57 mm 1.59°); 2 px 1.90 mm 1.93° (1.51 mm 1.48°); 3 px 1.97 mm
  // 2.02° (1.49 mm 1.47°); 5 px 2.29 mm 2.12° (1.48 mm 1.46°): 2 and 3 px
  // trade within the runs' noise, and 3 stays.
  double mirror_asymmetry_px = 3.0;
  double mirror_prior_margin_deg = 1.0;
  // Without the point spacing (learned points), with an incision estimate:
  // when the chosen pair, after every rule above, fits the incision badly —
  // the cost of fusing it with the incision prior alone (FusePose: the line
  // ends' and junction's moves in their σ, the axis' angle to the incision
  // in the prior's; a sum of squares) is over incision_pair_recheck_cost —
  // the edge search's runner-up pairs are refined as the chosen one was and
  // solved, and the one that fits best is taken if its cost is under
  // incision_pair_recheck_cost and under incision_pair_cost_ratio × the
  // chosen pair's. A pair from a shadow's border or a tissue edge gives a
  // pose tens of mm off in depth that the prior cannot reconcile (the
  // selection set: costs 94-3,800); a right pair's is under 2 on 99 % of
  // frames (docs/geometry-pipeline.md, edges item 7; 10 beat 25 and 50 on
  // the small frames and quick moves, 5 turned quick moves' orientation
  // worse). 0: off.
  double incision_pair_recheck_cost = 10.0;
  double incision_pair_cost_ratio = 0.25;
  // After that recheck: a pose whose pair still fits the incision at a cost
  // over this (the same cost; the runner-up's when one was taken) is not
  // given (failed_stage "pose"): no runner-up reconciled it, and such poses
  // are mostly gross errors, which hurt a skills report more than a frame
  // without a pose (a 50 mm jump is path length and jerk). Its pose
  // without the prior is still learned from, as before, so that a moved
  // trocar still resets the estimate. Measured over eleven generated sets
  // (4,620 frames with a tool; docs/geometry-pipeline.md, edges item 8):
  // off 46 poses over 3 mm; 20, 30 or 50: 35, 12 poses fewer (11 of them
  // over 3 mm, the other 2.4 mm off); 100: 36; 300: 38. Real in-vivo frames:
  // no change (no incision estimate forms there). The threshold was chosen
  // on those sets (the plateau's lenient end). 0: off.
  double max_pose_incision_cost = 50.0;
  // canny_chroma's second chance (AddBrightnessEdges, faint brightness
  // edges added and the search run again) is taken when the edges hold no
  // shaft-wide pair, and also when the chosen pair's midline strays this far
  // from the points' line (px, mean of its ends): the points lie on the
  // projected axis, so such a pair has at least one side that is not the
  // shaft's (a tissue border, the stripe's edge). The retry's pair is kept
  // only if its midline is closer. 0: only when no pair is found.
  double second_chance_asymmetry_px = 6.0;
  ContourOptions contour;
  EdgeSearchOptions edges;
  // The learned edge refiner (edge_detection/edge_refiner.h), run on the
  // chosen pair at the end of the edge stage; the caller (eval, the
  // tracker) owns the network and passes it in GeometryWork.
  EdgeRefinerOptions edge_refiner;
  TipDetectionOptions tip;
  // A frame whose tip stage finds no shaft/head junction gets a second run
  // with points 2-5 folded through point 1 onto its other side
  // (GeometryReflectRetry): the detector's direction taken as wrong. In
  // vivo, on long metal heads, it put points 3-5 on the head, and the pair
  // followed them off the shaft's end, where no junction lies.
  bool reflect_retry = true;
  PoseEstimationOptions pose;
  void Check() const;
  // Pairing, the mirror rule and retry and the refinement are remedies for
  // the clutter of Canny edges (specular stripe, shadows); on a mask's clean
  // outline they only cost accuracy (measured: docs/geometry-pipeline.md), so
  // the mask variant switches them off.
  void ApplyContourDefaults();
};

struct GeometryResult {
  bool ok = false;
  std::string failed_stage;  // contour, edges, tip or pose
  std::string reason;
  EdgeSearchResult edges;
  TipDetectionResult tip;
  PoseEstimate pose;
  double contour_ms = 0, edges_ms = 0, tip_ms = 0, pose_ms = 0;
  double point_residual_px = -1;  // RMS reprojection error of the points (-1: not computed)
  bool mirrored_pair = false;     // the pose came from a side and its mirror image (mirror_retry_residual_px)
  // The pose came from the points folded through point 1 (reflect_retry);
  // GeometryWork::points holds them as folded.
  bool points_reflected = false;
  // No pair met the width floor; the mask's lower floor found one
  // (width_floor_mask_fallback).
  bool width_floor_lowered = false;
  // No side scored edges.min_score; the pair came from the search with
  // faint_edges_min_score.
  bool faint_edges = false;
  // The pair was a runner-up, taken for agreeing with the incision
  // (incision_pair_recheck_cost). Its pose is not learned from (it would
  // only confirm the estimate): pose_without_prior.ok is false.
  bool pair_chosen_by_incision = false;
  // The chosen pair's fit to the incision before the recheck (FusePose's
  // cost with the prior alone; -1: not computed) and its unfused axis'
  // angle to the incision (deg).
  double pair_incision_cost = -1;
  double pair_incision_angle_deg = -1;
  // The same for the pose's final pair, after the recheck (-1: not computed).
  double pose_incision_cost = -1;
  // The pose was withheld for that cost (max_pose_incision_cost); its pose
  // without the prior stays learnable (pose_without_prior.ok).
  bool rejected_by_incision = false;
  EdgeRefinement edge_refinement;  // what the learned edge refiner moved (nothing when it is off)
  // The pose before the incision prior was fused (what the incision
  // estimator learns from), and whether the prior shaped `pose`. Its `ok`
  // says whether the frame may be learned from, with or without a pose:
  // false for a runner-up pair and for a pose refused by
  // max_point_residual_px, true for one withheld by max_pose_incision_cost.
  PoseEstimate pose_without_prior;
  bool incision_prior_used = false;
};

// Mean signed distance (px) of `found`'s two ends from the true edge line
// `truth`, positive on the side away from the shaft's other edge `other`
// (the pair too wide): per_frame.csv's left_edge_err_px / right_edge_err_px.
double SignedEdgeError(const ImageSegment& found, const EdgeLine2d& truth, const EdgeLine2d& other);
// The found pair's width error (px, + too wide) at its tip and base ends,
// measured in the undistorted image against the true edge lines:
// per_frame.csv's width_err_tip_px / width_err_base_px.
std::pair<double, double> PairWidthErrorAtEnds(const CameraModel& camera, const ImageSegment& left,
                                               const ImageSegment& right, const EdgeLine2d& truth_left,
                                               const EdgeLine2d& truth_right);

// One frame through contour → edges → tip → pose.
// `point_index[i]` is the number (0-4) of points[i] among the five; empty
// means 0, 1, 2, ... `point_spacing_mm` (0: unknown) bounds the shaft's
// apparent width from below (see EdgeDetector::Process). `incision` (may be
// null) supplies the incision prior; RunGeometry does not update it.
GeometryResult RunGeometry(const cv::Mat& bgr, const std::vector<cv::Point2d>& points, const CameraModel& camera,
                           const GeometryPipelineOptions& options, const std::vector<int>& point_index = {},
                           double point_spacing_mm = 0.0, const ShaftMaskView& shaft_mask = ShaftMaskView(),
                           const IncisionEstimator* incision = nullptr, EdgeRefiner* edge_refiner = nullptr);

// The same computation split at the module boundaries, so that the tracker
// can run each module on its own thread (tracker/) and still give exactly
// RunGeometry's result. Each stage returns false when the frame failed
// (result.failed_stage / reason say why) and later stages must be skipped.
struct GeometryWork {
  std::vector<cv::Point2d> points;  // present shaft points, tip first
  std::vector<int> point_index;     // their numbers 0-4
  double spacing_mm = 0.0;
  cv::Mat bgr;   // the frame (set by the contour stage; the edge refiner reads it)
  cv::Mat grey;
  // The learned mask's median width across the points' line (px; 0: no mask).
  double mask_width_px = 0.0;
  // The width floors the edge stage ended with (px; 0: none): the
  // tip/pose stage's recheck of the pair (incision_pair_recheck_cost)
  // searches at them.
  double edge_min_width_px = 0.0, edge_spacing_floor_px = 0.0;
  const IncisionEstimator* incision = nullptr;  // the caller's, read by the tip/pose stage (may be null)
  // The caller's, run by the edge stage and by the tip/pose stage's recheck
  // (may be null: off); a threaded caller sets each stage's own.
  EdgeRefiner* edge_refiner = nullptr;
  const CameraModel* camera = nullptr;          // the frame's calibration, for the edge refiner (may be null)
  ContourResult contour;
  GeometryResult result;
};
// The contour variant's needs of the detector, checked before any frame:
// kSegmentation reads a shaft mask, which a YOLO model has not (InputError
// saying what to use instead).
void CheckDetectorForContour(const ContourOptions& contour, const PixelDetector& detector);

bool GeometryContourStage(const cv::Mat& bgr, const ShaftMaskView& shaft_mask, const GeometryPipelineOptions& options,
                          GeometryWork* work);
bool GeometryEdgeStage(const GeometryPipelineOptions& options, GeometryWork* work);
bool GeometryTipPoseStage(const CameraModel& camera, const GeometryPipelineOptions& options, GeometryWork* work);
// After a tip stage that found no junction (options.reflect_retry): the three stages
// again with points 2-5 folded through point 1 onto the side that holds the
// fewer of them (all reflected when they lie on one side). On success
// replaces *work with the retry's (result.points_reflected; the stage times
// include the failed run's) and returns true; otherwise adds the retry's
// time to *work's and leaves its result. RunGeometry calls it; the tracker
// calls it on its pose thread with an edge refiner of that thread's own.
bool GeometryReflectRetry(const cv::Mat& bgr, const ShaftMaskView& shaft_mask, const CameraModel& camera,
                          const GeometryPipelineOptions& options, EdgeRefiner* edge_refiner, GeometryWork* work);

struct EvalOptions {
  // "oracle" (ground truth + noise), or a learned detector: "model" (the
  // shipped one) or PATH.onnx, loaded with detector_options.
  std::string detector = "oracle";
  DetectorOptions detector_options;
  double oracle_noise_px = 2.0;
  // Probability that each of points 3, 4, 5 is dropped.
  double oracle_dropout = 0.1;
  uint64_t seed = 1;
  int max_frames = 0;  // 0: all
  int camera = -1;     // -1: all scopes
  // Diagnostics: write DIR/debug/<frame>_<camera>.jpg for frames whose tip is
  // off by more than this (mm; no pose counts as off), at most debug_max_frames
  // of them. The picture shows the contour's edges, the true edge lines, the
  // estimated ones and the points, so a user sees which edge the search took.
  double debug_error_mm = 0.0;  // 0: none
  int debug_max_frames = 50;
  // Offline incision prior: learn each scope's incision from all its frames
  // first, then fuse every frame with it (the tracker's --two-pass), instead
  // of from the earlier frames only, as a live run must.
  bool incision_whole_run = false;
  // Offline depth smoothing along each pose's ray (pose_estimation/
  // depth_smoothing.h; the tracker's --smooth-depth-s): a pass computes the
  // poses first, the measured pass scores the smoothed ones. Off by default.
  DepthSmoothingOptions depth_smoothing;
  // Scopes narrower than this (px) are evaluated upscaled to it, as the
  // tracker runs them (TrackerOptions::min_working_width_px); 0: never.
  double min_working_width_px = 1280.0;
  void Check() const;
};

// Evaluates, writes DIR/per_frame.csv and DIR/summary.json, returns the summary.
Json Evaluate(const Dataset& data, const EvalOptions& eval, const GeometryPipelineOptions& pipeline,
              const std::string& out_dir, bool show_progress);

// A readable table of a summary.
std::string FormatSummary(const Json& summary);

// The paper's Table 1 sweep: λ_shift-step ∈ {1,2,3} × θ_rotate-step ∈
// {0.1,0.5,1.0} × contour variant; writes DIR/sweep.md and DIR/sweep.csv.
Json Sweep(const Dataset& data, const EvalOptions& eval, const GeometryPipelineOptions& base, const std::string& out_dir,
           bool show_progress);

}  // namespace lapose
