// The real-time tracker: the five modules as pipeline stages, each on its own
// thread, joined by bounded queues (the reference paper's Sec. III-C, Fig. 6):
//
//   capture → [q] → pixel detection → [q] → contour → [q] → edges → [q] → tip + pose → sink
//
// Live mode: keep-newest queues; a stage that falls behind makes the queue
// before it drop its oldest frame, so the output stays current (every drop
// counted). Offline mode: blocking queues; every frame is processed, in
// order, the stages overlapping on all cores.
// Every frame is stamped at capture (frame_id, capture_us); per-stage times
// and the end-to-end latency travel with it. The modules are the same
// single-threaded code that `lapose eval` runs (GeometryContourStage, ...), so
// a frame gets the same pose in live mode, in offline mode and in eval.
// This is the only place in lapose that starts threads.
#pragma once

#include <Eigen/Core>
#include <atomic>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "lapose/camera/camera.h"
#include "lapose/camera/working_resolution.h"
#include "lapose/eval/evaluation.h"
#include "lapose/pixel_detection/pixel_detection.h"
#include "lapose/pose_estimation/incision.h"
#include "lapose/tracker/frame_source.h"
#include "lapose/util/config.h"

namespace lapose {

struct TrackerOptions {
  std::string mode = "live";  // live or offline
  int queue_capacity = 2;     // frames per queue between two stages
  // Records (with their frames) the outputs — files, overlay video, preview,
  // OpenIGTLink — may fall behind the last stage before it waits for them.
  // They run on their own thread: an overlay encoder is slow on its first
  // frames, and on the pose stage's thread it made a live run drop frames.
  int output_queue_capacity = 16;
  // Replay a file at this rate (frames/s) as a camera would deliver it; 0:
  // as fast as frames can be read. Live mode from a file defaults to the
  // file's own fps (set by the caller); cameras pace themselves.
  double pace_fps = 0.0;
  // A frame without a pose repeats the last good pose for up to this many
  // frames, flagged status "held" (the paper's Sec. IV-C); 0: never.
  int hold_last_good_frames = 0;
  // Region of interest from the previous pose: when the detector finds no
  // instrument in a frame, or a single point, the points are predicted from
  // the last pose measured from detected points (its axis projected at the
  // point spacing; moved onto the single point; PredictPoints), up to this
  // many frames after it, and contour, edges, tip and pose run on this frame
  // around them. A pose found so is measured from this frame's edges; status
  // "tracked". 0: never (the detector alone decides).
  int predict_from_last_pose_frames = 3;
  // Frames narrower than this (px) are upscaled to it, and the camera with
  // them, for the geometry stages, which were tuned on 1080p
  // (camera/working_resolution.h: 640x360 frames 27 mm, 62° -> 1.30 mm,
  // 2.15°; 960x540 5.4 mm, 4.0° -> 0.55 mm, 0.29°). The detector sees the
  // frame as it came. Outputs stay in the input's pixels. 0: never.
  double min_working_width_px = 1280.0;
  // One-Euro filter on the tip and axis (Casiez et al. 2012); off by default
  // and off for evaluation, which must see raw per-frame poses.
  bool filter = false;
  double filter_min_cutoff_hz = 1.0;
  double filter_beta = 0.05;  // cutoff gain per mm/s of tip speed
  double filter_d_cutoff_hz = 1.0;
  DetectorOptions detector;
  GeometryPipelineOptions geometry;
  void Check() const;
  Json ToJson() const;
  void UpdateFromJson(const Json& j, const std::string& where);
};

// One output row per processed frame.
struct TrackRecord {
  int64_t frame_id = 0;     // order of capture (0, 1, 2, ... over frames read)
  int64_t input_index = 0;  // position in the input
  int64_t capture_us = 0;   // steady clock at capture, relative to the run's start
  double input_time_s = 0;
  int64_t input_sequence = 0;  // SourceFrame::sequence: a dataset's sequence, else 0
  std::string status;       // ok, tracked, held, no_pose, no_tool
  std::string reason;       // why not ok
  bool has_pose = false;    // tip/axis below are meaningful (ok or held)
  Eigen::Vector3d tip_in_cam_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_in_cam = Eigen::Vector3d::Zero();
  double confidence = 0;    // mean confidence of the detected points when ok
  // Instruments the detector saw (0, 1, 2, ...); with more than one the
  // tracked one is that with the most confident tip, and `reason` says so.
  int instruments = 0;
  // The incision prior shaped this pose (the incision was placed from
  // earlier frames of this run).
  bool incision_prior = false;
  // The pose came from points 2-5 folded through point 1 after the
  // detector's own failed (GeometryReflectRetry); `points` are the folded.
  bool points_reflected = false;
  // The edge pair is a runner-up, taken because the chosen one fitted the
  // incision prior badly (GeometryPipelineOptions::incision_pair_recheck_cost).
  bool pair_by_incision = false;
  // A side's edges were too faint for the edge search's score; the pair came
  // from its last search (GeometryPipelineOptions::faint_edges_min_score).
  bool faint_edges = false;
  // How well the pose's pair fits the incision prior (the cost of fusing
  // them, a sum of squares in units of sigma: under 2 on 99 % of right
  // pairs, tens to thousands on wrong ones); -1 where not computed (no
  // estimate yet, points with their spacing). Set with or without a pose:
  // a pose withheld for it (max_pose_incision_cost) carries it too.
  double incision_cost = -1;
  double point_residual_px = -1;
  std::array<ShaftPoint, 5> points;
  bool has_edges = false;
  ImageSegment left, right;
  cv::Point2d junction_px;
  // The pose's tip projected into the frame (distorted px): the tip as the
  // whole pipeline places it, usually more precise than the detector's
  // point 1 (unseen-scope set: 1.15 against 2.07 px mean; the demo scene
  // 1.57 against 1.72). Set with a pose.
  bool has_tip_px = false;
  cv::Point2d tip_px;
  // All five points as the pose places them: the axis points k x the
  // detector's point spacing from the pose's tip (k = 0..4), projected into
  // the frame (distorted px). Where the detector's points 2-5 are tens of px
  // off along the shaft (it has to guess the spacing from one 320x192 look),
  // these are within 1-3 px (unseen-scope set, live: 0.29 / 0.61 / 1.18 /
  // 1.84 / 2.45 px mean; docs/tracker.md). A point behind the camera or
  // outside the frame is absent (conventions.md). Set with a pose.
  std::array<std::optional<cv::Point2d>, 5> pose_points_px{};
  // Per-stage wall time (ms) and the end-to-end latency: capture → pose.
  double detect_ms = 0, contour_ms = 0, edges_ms = 0, tip_pose_ms = 0, latency_ms = 0;
  // Stage start/end times (µs from the run's start) for timeline plots:
  // detect, contour, edges, pose.
  std::array<int64_t, 4> start_us{}, end_us{};
};

struct TrackSummary {
  int64_t frames_read = 0, frames_processed = 0, frames_dropped = 0, frames_with_pose = 0, frames_held = 0;
  int64_t frames_with_several_instruments = 0;
  int64_t frames_tracked = 0;  // pose from points predicted by the previous pose (status "tracked")
  // Poses shaped by the incision prior, and the incision learned (camera frame).
  int64_t frames_with_incision_prior = 0;
  int64_t frames_points_reflected = 0;  // ok poses from the folded points (GeometryReflectRetry)
  int64_t frames_pair_by_incision = 0;  // ok poses from a runner-up pair (incision_pair_recheck_cost)
  int64_t frames_faint_edges = 0;       // ok poses from sides under edges.min_score (faint_edges_min_score)
  int64_t frames_rejected_by_incision = 0;  // poses withheld for their fit to the incision (max_pose_incision_cost)
  int64_t frames_detector_rechecked = 0;  // DetectorOptions::recheck_jump_fraction fired
  // The priors came from an earlier pass (Tracker::UseIncision) made of
  // this many stretches (the scope or trocar moved between two).
  bool incision_from_earlier_pass = false;
  int incision_stretches = 0;
  bool has_incision = false;
  Eigen::Vector3d incision_in_cam_mm = Eigen::Vector3d::Zero();
  // The run's own estimator at the end: refits refused for the axes'
  // spread about the point (IncisionOptions::max_spread_deg) and the last
  // fit's spread (deg, -1: never fitted).
  int incision_fits_too_spread = 0;
  double incision_spread_deg = -1;
  int64_t unreadable_frames = 0;
  std::vector<int64_t> dropped_per_queue;  // before detect, contour, edges, pose
  double elapsed_s = 0, fps = 0;
  double latency_p50_ms = 0, latency_p95_ms = 0;
  double detect_ms = 0, contour_ms = 0, edges_ms = 0, tip_pose_ms = 0;  // medians
  std::string end_reason;
  // The frames' size and the size the pipeline worked at (the same unless
  // TrackerOptions::min_working_width_px upscaled them).
  cv::Size input_size, working_size;
  // The learned edge refiner's model path ("none": off); the small-frame
  // one where the frames are upscaled enough (EdgeRefinerOptions).
  std::string edge_refiner_model = "none";
  Json ToJson() const;
};

// Where a frame's geometry looks when its detector found fewer than two
// points: the last measured pose's axis points (`tip_in_cam_mm`,
// `axis_in_cam`) at `spacing_mm`, projected into `frame`, from point 1 up to
// the first one out of view. Where the detector found one point, every
// point is moved by that point's offset from its prediction (`anchor`: its
// index; -1 when nothing was moved). Where fewer than two points stay in
// view, the spacing is halved, twice at most (`spacing_mm` says which was
// used); fewer than two points in `px` means there is nothing to look at.
struct PredictedPoints {
  std::vector<cv::Point2d> px;
  std::vector<int> index;  // 0..4: point k at k x spacing_mm from the tip
  double spacing_mm = 0;
  int anchor = -1;
};
PredictedPoints PredictPoints(const CameraModel& camera, const cv::Size& frame, const Eigen::Vector3d& tip_in_cam_mm,
                              const Eigen::Vector3d& axis_in_cam, double spacing_mm, const PixelDetection& detection);

class Tracker {
 public:
  // Loads the detector (throws InputError on a bad model or options).
  Tracker(const TrackerOptions& options, const CameraModel& camera);
  // With a detector of the caller's (tests; options.detector is ignored).
  Tracker(const TrackerOptions& options, const CameraModel& camera, std::unique_ptr<PixelDetector> detector);
  ~Tracker();
  // Called on the last stage's thread, in frame order, for every processed
  // frame. An exception from the sink stops the run and is rethrown by Run.
  using Sink = std::function<void(const TrackRecord& record, const cv::Mat& bgr)>;
  // Runs until the input ends or *cancel becomes true; outputs flushed.
  TrackSummary Run(FrameSource& source, const Sink& sink, const std::atomic<bool>* cancel = nullptr);
  double point_spacing_mm() const;

  // Two passes over a recording (IncisionSchedule): the first Run learns the
  // incision causally, as always; learned_incision() then holds its
  // schedule, and after UseIncision(it) later Runs over the same input read
  // each frame's prior from it (by frame_id, the order of capture) and
  // learn none. Both passes should be offline: a live run drops frames.
  const IncisionSchedule& learned_incision() const;
  void UseIncision(const IncisionSchedule& schedule);

 private:
  struct Impl;
  Impl* impl_;
};

}  // namespace lapose
