#include "lapose/tracker/tracker.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <memory>
#include <cstdio>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <thread>

#include "lapose/tracker/bounded_queue.h"
#include "lapose/util/error.h"
#include "lapose/util/stats.h"

namespace lapose {
namespace {

using Clock = std::chrono::steady_clock;

// The axis points k x spacing_mm from the tip (k = 0..4), projected by
// `camera` and moved by `shift_px`; absent behind the camera or outside
// `frame` (conventions.md).
std::array<std::optional<cv::Point2d>, 5> AxisPointsPx(const CameraModel& camera, const cv::Size& frame,
                                                       const Eigen::Vector3d& tip_in_cam_mm,
                                                       const Eigen::Vector3d& axis_in_cam, double spacing_mm,
                                                       const cv::Point2d& shift_px = {}) {
  std::array<std::optional<cv::Point2d>, 5> out;
  for (int k = 0; k < 5; ++k) {
    const Eigen::Vector3d p = tip_in_cam_mm + (k * spacing_mm) * axis_in_cam;
    if (p.z() <= 1) continue;
    const cv::Point2d q = camera.Project(p) + shift_px;
    if (q.x < 0 || q.y < 0 || q.x > frame.width - 1 || q.y > frame.height - 1) continue;
    out[k] = q;
  }
  return out;
}

struct Work {
  SourceFrame frame;
  cv::Mat bgr;          // the frame at the working resolution (the stages' input)
  bool scaled = false;  // bgr is frame.bgr upscaled (pixel outputs map back)
  int64_t frame_id = 0, capture_us = 0;
  PixelDetection detection;
  GeometryWork geo;
  bool failed = false;
  std::string reason, failed_stage;
  std::array<int64_t, 4> start_us{}, end_us{};
};
using WorkPtr = std::unique_ptr<Work>;
using Queue = BoundedQueue<WorkPtr>;

// One-Euro low-pass with a speed-adaptive cutoff (Casiez, Roussel, Vogel,
// CHI 2012): little lag when the tool moves, little jitter when it rests.
class OneEuro {
 public:
  OneEuro(double min_cutoff, double beta, double d_cutoff) : mc_(min_cutoff), beta_(beta), dc_(d_cutoff) {}
  Eigen::Vector3d Filter(const Eigen::Vector3d& x, double t_s) {
    if (!init_ || !(t_s > t_)) {
      init_ = true;
      x_ = x;
      dx_.setZero();
      t_ = t_s;
      return x;
    }
    const double dt = t_s - t_;
    t_ = t_s;
    const Eigen::Vector3d dx = (x - x_) / dt;
    dx_ += Alpha(dc_, dt) * (dx - dx_);
    const double cutoff = mc_ + beta_ * dx_.norm();
    x_ += Alpha(cutoff, dt) * (x - x_);
    return x_;
  }
  void Reset() { init_ = false; }

 private:
  static double Alpha(double cutoff_hz, double dt) {
    const double tau = 1.0 / (2 * M_PI * cutoff_hz);
    return 1.0 / (1.0 + tau / dt);
  }
  double mc_, beta_, dc_;
  bool init_ = false;
  double t_ = 0;
  Eigen::Vector3d x_, dx_;
};

}  // namespace

PredictedPoints PredictPoints(const CameraModel& camera, const cv::Size& frame, const Eigen::Vector3d& tip_in_cam_mm,
                              const Eigen::Vector3d& axis_in_cam, double spacing_mm, const PixelDetection& detection) {
  // A point this frame's detector did find says where the tool is now; the
  // last pose says which way the shaft runs from it (the direction changes
  // little from frame to frame, the position more). Moved along the shaft,
  // the points stay a fair guess; the edge search's shift and rotation cover
  // the rest. Near the frame's border the model's spacing can put every
  // point but the first out of view (real frames: a large instrument
  // entering from the side, models/README.md), hence the halving.
  int found = -1;
  if (detection.NumPresent() == 1)
    for (int k = 0; k < 5; ++k)
      if (detection.points[k].present) found = k;
  PredictedPoints out;
  for (int halvings = 0; halvings <= 2; ++halvings) {
    out.spacing_mm = spacing_mm / (1 << halvings);
    // The shift from the detected point's prediction, wherever that falls
    // (in view or not: the tool may have moved into view since the last pose).
    cv::Point2d shift;
    out.anchor = -1;
    if (found >= 0) {
      const Eigen::Vector3d at = tip_in_cam_mm + (found * out.spacing_mm) * axis_in_cam;
      if (at.z() > 1) {
        out.anchor = found;
        shift = detection.points[found].px - camera.Project(at);
      }
    }
    const auto predicted = AxisPointsPx(camera, frame, tip_in_cam_mm, axis_in_cam, out.spacing_mm, shift);
    out.px.clear();
    out.index.clear();
    for (int k = 0; k < 5 && predicted[k]; ++k) {
      out.px.push_back(*predicted[k]);
      out.index.push_back(k);
    }
    if (out.px.size() >= 2) break;
  }
  return out;
}

void TrackerOptions::Check() const {
  if (mode != "live" && mode != "offline") throw InputError("--mode '" + mode + "': use live or offline");
  if (queue_capacity < 1 || queue_capacity > 64) throw InputError("--queue-capacity must be in 1..64");
  if (output_queue_capacity < 1 || output_queue_capacity > 256)
    throw InputError("output_queue_capacity must be in 1..256 (frames; each holds one input frame in memory)");
  if (!(pace_fps >= 0)) throw InputError("--pace-fps must be >= 0");
  if (hold_last_good_frames < 0) throw InputError("--hold-frames must be >= 0");
  if (predict_from_last_pose_frames < 0) throw InputError("--predict-frames must be >= 0");
  if (!(min_working_width_px >= 0)) throw InputError("--min-working-width must be >= 0 (px; 0: never upscale)");
  if (!(filter_min_cutoff_hz > 0 && filter_beta >= 0 && filter_d_cutoff_hz > 0))
    throw InputError("filter: need min_cutoff_hz > 0, beta >= 0, d_cutoff_hz > 0");
  detector.Check();
  geometry.Check();
}

Json TrackerOptions::ToJson() const {
  return {{"mode", mode},
          {"queue_capacity", queue_capacity},
          {"output_queue_capacity", output_queue_capacity},
          {"pace_fps", pace_fps},
          {"hold_last_good_frames", hold_last_good_frames},
          {"predict_from_last_pose_frames", predict_from_last_pose_frames},
          {"min_working_width_px", min_working_width_px},
          {"filter", {{"enabled", filter}, {"min_cutoff_hz", filter_min_cutoff_hz}, {"beta", filter_beta},
                      {"d_cutoff_hz", filter_d_cutoff_hz}}},
          {"detector", {{"model", detector.model}, {"refiner", detector.refiner},
                        {"refiner_views", detector.refiner_views}, {"detector_views", detector.detector_views},
                        {"recheck_jump_fraction", detector.recheck_jump_fraction},
                        {"format", detector.format},
                        {"input_width", detector.input_width}, {"input_height", detector.input_height},
                        {"confidence_threshold", detector.confidence_threshold}, {"threads", detector.threads},
                        {"max_instruments", detector.max_instruments},
                        {"tip_runner_up_margin_logit", detector.tip_runner_up_margin_logit},
                        {"min_instrument_separation_px", detector.min_instrument_separation_px},
                        {"min_instrument_offset_px", detector.min_instrument_offset_px},
                        {"orient_min_contrast", detector.orient_min_contrast},
                        {"use_offsets", detector.use_offsets},
                        {"yolo_input_width", detector.yolo_input_width},
                        {"yolo_input_height", detector.yolo_input_height},
                        {"yolo_point_spacing_mm", detector.yolo_point_spacing_mm}}},
          {"contour", ContourVariantName(geometry.contour.variant)},
          {"edges", {{"theta_rotate_deg", geometry.edges.theta_rotate_deg},
                     {"theta_rotate_step_deg", geometry.edges.theta_rotate_step_deg},
                     {"lambda_shift_px", geometry.edges.lambda_shift_px},
                     {"min_length_px", geometry.edges.min_length_px},
                     {"min_score", geometry.edges.min_score},
                     {"pair_base_asymmetry_weight", geometry.edges.pair_base_asymmetry_weight},
                     {"lambda_shift_step_px", geometry.edges.lambda_shift_step_px},
                     {"subpixel_refine", geometry.edges.subpixel_refine},
                     {"refine_gamma", geometry.edges.refine_gamma},
                     {"ramp_foot_min_rise", geometry.edges.ramp_foot_min_rise}}},
          {"edge_refiner", {{"model", geometry.edge_refiner.model},
                            {"small_frame_model", geometry.edge_refiner.small_frame_model},
                            {"small_frame_min_upscale", geometry.edge_refiner.small_frame_min_upscale},
                            {"strips_per_side", geometry.edge_refiner.strips_per_side},
                            {"max_span_widths", geometry.edge_refiner.max_span_widths},
                            {"undistorted_fit", geometry.edge_refiner.undistorted_fit},
                            {"max_move_px", geometry.edge_refiner.max_move_px},
                            {"passes", geometry.edge_refiner.passes},
                            {"repeat_move_px", geometry.edge_refiner.repeat_move_px}}},
          {"tip",
           {{"rim_fit", geometry.tip.rim_fit},
            {"rim_gamma", geometry.tip.rim_gamma},
            {"min_contrast", geometry.tip.min_contrast}}},
          {"max_point_residual_px", geometry.max_point_residual_px},
          {"mirror_retry_residual_px", geometry.mirror_retry_residual_px},
          {"fuse_points_sigma_px", geometry.fuse_points_sigma_px},
          {"fuse_edges_sigma_px", geometry.fuse_edges_sigma_px},
          {"fuse_junction_sigma_px", geometry.fuse_junction_sigma_px},
          {"incision", {{"prior_sigma_deg", geometry.incision.prior_sigma_deg},
                        {"window_frames", geometry.incision.window_frames},
                        {"min_frames", geometry.incision.min_frames},
                        {"refit_every_frames", geometry.incision.refit_every_frames},
                        {"max_direction_sigma_deg", geometry.incision.max_direction_sigma_deg},
                        {"min_distance_mm", geometry.incision.min_distance_mm},
                        {"reset_angle_deg", geometry.incision.reset_angle_deg},
                        {"reset_consistency_deg", geometry.incision.reset_consistency_deg},
                        {"max_spread_deg", geometry.incision.max_spread_deg},
                        {"plane_weight", geometry.incision.plane_weight},
                        {"tilt_distance_exponent", geometry.incision.tilt_distance_exponent}}},
          {"mirror_asymmetry_px", geometry.mirror_asymmetry_px},
          {"reflect_retry", geometry.reflect_retry},
          {"mirror_prior_margin_deg", geometry.mirror_prior_margin_deg},
          {"incision_pair_recheck_cost", geometry.incision_pair_recheck_cost},
          {"incision_pair_cost_ratio", geometry.incision_pair_cost_ratio},
          {"max_pose_incision_cost", geometry.max_pose_incision_cost},
          {"second_chance_asymmetry_px", geometry.second_chance_asymmetry_px},
          {"use_point_spacing", geometry.use_point_spacing},
          {"mask_width_floor", geometry.mask_width_floor},
          {"width_floor_mask_fallback", geometry.width_floor_mask_fallback},
          {"faint_edges_min_score", geometry.faint_edges_min_score},
          {"shaft_radius_mm", geometry.pose.shaft_radius_mm}};
}

void TrackerOptions::UpdateFromJson(const Json& j, const std::string& where) {
  JsonFields f(j, where);
  f.Get("mode", &mode);
  f.Get("queue_capacity", &queue_capacity);
  f.Get("output_queue_capacity", &output_queue_capacity);
  f.Get("pace_fps", &pace_fps);
  f.Get("hold_last_good_frames", &hold_last_good_frames);
  f.Get("predict_from_last_pose_frames", &predict_from_last_pose_frames);
  f.Get("min_working_width_px", &min_working_width_px);
  f.GetObject("filter", [&](const Json& s, const std::string& w) {
    JsonFields g(s, w);
    g.Get("enabled", &filter);
    g.Get("min_cutoff_hz", &filter_min_cutoff_hz);
    g.Get("beta", &filter_beta);
    g.Get("d_cutoff_hz", &filter_d_cutoff_hz);
    g.Finish();
  });
  f.GetObject("detector", [&](const Json& s, const std::string& w) {
    JsonFields g(s, w);
    g.Get("model", &detector.model);
    g.Get("refiner", &detector.refiner);
    g.Get("refiner_views", &detector.refiner_views);
    g.Get("detector_views", &detector.detector_views);
    g.Get("recheck_jump_fraction", &detector.recheck_jump_fraction);
    g.Get("input_width", &detector.input_width);
    g.Get("input_height", &detector.input_height);
    g.Get("format", &detector.format);
    g.Get("confidence_threshold", &detector.confidence_threshold);
    g.Get("threads", &detector.threads);
    g.Get("max_instruments", &detector.max_instruments);
    g.Get("tip_runner_up_margin_logit", &detector.tip_runner_up_margin_logit);
    g.Get("min_instrument_separation_px", &detector.min_instrument_separation_px);
    g.Get("min_instrument_offset_px", &detector.min_instrument_offset_px);
    g.Get("orient_min_contrast", &detector.orient_min_contrast);
    g.Get("use_offsets", &detector.use_offsets);
    g.Get("yolo_input_width", &detector.yolo_input_width);
    g.Get("yolo_input_height", &detector.yolo_input_height);
    g.Get("yolo_point_spacing_mm", &detector.yolo_point_spacing_mm);
    g.Finish();
  });
  std::string contour = ContourVariantName(geometry.contour.variant);
  f.Get("contour", &contour);
  geometry.contour.variant = ParseContourVariant(contour);
  f.GetObject("edges", [&](const Json& s, const std::string& w) {
    JsonFields g(s, w);
    g.Get("theta_rotate_deg", &geometry.edges.theta_rotate_deg);
    g.Get("theta_rotate_step_deg", &geometry.edges.theta_rotate_step_deg);
    g.Get("lambda_shift_px", &geometry.edges.lambda_shift_px);
    g.Get("min_length_px", &geometry.edges.min_length_px);
    g.Get("min_score", &geometry.edges.min_score);
    g.Get("pair_base_asymmetry_weight", &geometry.edges.pair_base_asymmetry_weight);
    g.Get("lambda_shift_step_px", &geometry.edges.lambda_shift_step_px);
    g.Get("subpixel_refine", &geometry.edges.subpixel_refine);
    g.Get("refine_gamma", &geometry.edges.refine_gamma);
    g.Get("ramp_foot_min_rise", &geometry.edges.ramp_foot_min_rise);
    g.Finish();
  });
  f.GetObject("edge_refiner", [&](const Json& s, const std::string& w) {
    JsonFields g(s, w);
    g.Get("model", &geometry.edge_refiner.model);
    // As --edge-refiner PATH.onnx alone does.
    if (s.contains("model") && !s.contains("small_frame_model")) geometry.edge_refiner.NamedWithoutSmallFrameModel();
    g.Get("small_frame_model", &geometry.edge_refiner.small_frame_model);
    g.Get("small_frame_min_upscale", &geometry.edge_refiner.small_frame_min_upscale);
    g.Get("strips_per_side", &geometry.edge_refiner.strips_per_side);
    g.Get("max_span_widths", &geometry.edge_refiner.max_span_widths);
    g.Get("undistorted_fit", &geometry.edge_refiner.undistorted_fit);
    g.Get("max_move_px", &geometry.edge_refiner.max_move_px);
    g.Get("passes", &geometry.edge_refiner.passes);
    g.Get("repeat_move_px", &geometry.edge_refiner.repeat_move_px);
    g.Finish();
  });
  f.GetObject("tip", [&](const Json& s, const std::string& w) {
    JsonFields g(s, w);
    g.Get("rim_fit", &geometry.tip.rim_fit);
    g.Get("rim_gamma", &geometry.tip.rim_gamma);
    g.Get("min_contrast", &geometry.tip.min_contrast);
    g.Finish();
  });
  f.Get("max_point_residual_px", &geometry.max_point_residual_px);
  f.Get("mirror_retry_residual_px", &geometry.mirror_retry_residual_px);
  f.Get("fuse_points_sigma_px", &geometry.fuse_points_sigma_px);
  f.Get("fuse_edges_sigma_px", &geometry.fuse_edges_sigma_px);
  f.Get("fuse_junction_sigma_px", &geometry.fuse_junction_sigma_px);
  f.GetObject("incision", [&](const Json& s, const std::string& w) {
    JsonFields g(s, w);
    g.Get("prior_sigma_deg", &geometry.incision.prior_sigma_deg);
    g.Get("window_frames", &geometry.incision.window_frames);
    g.Get("min_frames", &geometry.incision.min_frames);
    g.Get("refit_every_frames", &geometry.incision.refit_every_frames);
    g.Get("max_direction_sigma_deg", &geometry.incision.max_direction_sigma_deg);
    g.Get("min_distance_mm", &geometry.incision.min_distance_mm);
    g.Get("reset_angle_deg", &geometry.incision.reset_angle_deg);
    g.Get("reset_consistency_deg", &geometry.incision.reset_consistency_deg);
    g.Get("max_spread_deg", &geometry.incision.max_spread_deg);
    g.Get("plane_weight", &geometry.incision.plane_weight);
    g.Get("tilt_distance_exponent", &geometry.incision.tilt_distance_exponent);
    g.Finish();
  });
  f.Get("mirror_asymmetry_px", &geometry.mirror_asymmetry_px);
  f.Get("reflect_retry", &geometry.reflect_retry);
  f.Get("mirror_prior_margin_deg", &geometry.mirror_prior_margin_deg);
  f.Get("incision_pair_recheck_cost", &geometry.incision_pair_recheck_cost);
  f.Get("incision_pair_cost_ratio", &geometry.incision_pair_cost_ratio);
  f.Get("max_pose_incision_cost", &geometry.max_pose_incision_cost);
  f.Get("second_chance_asymmetry_px", &geometry.second_chance_asymmetry_px);
  f.Get("use_point_spacing", &geometry.use_point_spacing);
  f.Get("mask_width_floor", &geometry.mask_width_floor);
  f.Get("width_floor_mask_fallback", &geometry.width_floor_mask_fallback);
  f.Get("faint_edges_min_score", &geometry.faint_edges_min_score);
  f.Get("shaft_radius_mm", &geometry.pose.shaft_radius_mm);
  f.Finish();
}

Json TrackSummary::ToJson() const {
  Json incision = {{"frames_with_prior", frames_with_incision_prior},
                   {"placed", has_incision},
                   {"from_earlier_pass", incision_from_earlier_pass},
                   {"stretches", incision_stretches},
                   {"fits_too_spread", incision_fits_too_spread}};
  if (incision_spread_deg >= 0) incision["spread_deg"] = incision_spread_deg;
  if (has_incision) incision["in_cam_mm"] = {incision_in_cam_mm.x(), incision_in_cam_mm.y(), incision_in_cam_mm.z()};
  return {{"frames_read", frames_read},
          {"incision", incision},
          {"frames_processed", frames_processed},
          {"frames_dropped", frames_dropped},
          {"dropped_per_queue", dropped_per_queue},
          {"frames_with_pose", frames_with_pose},
          {"frames_held", frames_held},
          {"frames_tracked", frames_tracked},
          {"frames_points_reflected", frames_points_reflected},
          {"frames_pair_by_incision", frames_pair_by_incision},
          {"frames_faint_edges", frames_faint_edges},
          {"frames_rejected_by_incision", frames_rejected_by_incision},
          {"frames_detector_rechecked", frames_detector_rechecked},
          {"frames_with_several_instruments", frames_with_several_instruments},
          {"unreadable_frames", unreadable_frames},
          {"elapsed_s", elapsed_s},
          {"fps", fps},
          {"latency_ms", {{"p50", latency_p50_ms}, {"p95", latency_p95_ms}}},
          {"stage_ms", {{"detect", detect_ms}, {"contour", contour_ms}, {"edges", edges_ms}, {"tip_pose", tip_pose_ms}}},
          {"working_resolution", {{"input", {input_size.width, input_size.height}},
                                  {"working", {working_size.width, working_size.height}}}},
          {"edge_refiner_model", edge_refiner_model},
          {"end_reason", end_reason}};
}

struct Tracker::Impl {
  TrackerOptions o;
  CameraModel input_camera;  // as given: the frames' own
  WorkingResolution work;
  CameraModel camera;        // at the working resolution: what the stages use
  std::unique_ptr<PixelDetector> detector;
  // The edge refiner's network is not thread-safe: one for the edge stage,
  // one for the pose stage (its measurement around predicted points, the
  // reflect retry, the pair's recheck by the incision; null: off).
  std::unique_ptr<EdgeRefiner> edge_refiner, predicted_edge_refiner;
  IncisionSchedule learned;                  // the last Run's (finished)
  std::optional<IncisionSchedule> given;     // UseIncision's
};

Tracker::Tracker(const TrackerOptions& options, const CameraModel& camera, std::unique_ptr<PixelDetector> detector)
    : impl_(new Impl) {
  options.Check();
  if (options.geometry.contour.variant == ContourVariant::kMask)
    throw InputError("the tracker has no ground-truth masks: use --contour segmentation (the detector's mask) or a "
                     "Canny variant");
  impl_->o = options;
  impl_->input_camera = camera;
  impl_->work = WorkingResolution(camera, options.min_working_width_px);
  impl_->camera = impl_->work.camera();
  if (!detector) {
    DetectorOptions d = options.detector;
    // No frame-size mask: the width bound and the segmentation contour read
    // mask_logits (the contour rasterizes them around the points only).
    d.compute_mask = false;
    detector = MakePixelDetector(d);
  }
  CheckDetectorForContour(options.geometry.contour, *detector);
  impl_->detector = std::move(detector);
  // Frames upscaled enough to the working width get the small-frame model
  // (EdgeRefinerOptions::small_frame_model).
  const EdgeRefinerOptions edge_refiner = options.geometry.edge_refiner.ForUpscale(impl_->work.scale_x());
  impl_->edge_refiner = MakeEdgeRefiner(edge_refiner);
  ContourDetector::WarmUp();  // before the first frame, not inside it
  impl_->predicted_edge_refiner = MakeEdgeRefiner(edge_refiner);
}

Tracker::Tracker(const TrackerOptions& options, const CameraModel& camera) : Tracker(options, camera, nullptr) {}

Tracker::~Tracker() { delete impl_; }

double Tracker::point_spacing_mm() const { return impl_->detector->point_spacing_mm(); }

const IncisionSchedule& Tracker::learned_incision() const { return impl_->learned; }

void Tracker::UseIncision(const IncisionSchedule& schedule) {
  if (!schedule.finished()) throw std::logic_error("Tracker::UseIncision: the schedule's pass has not finished");
  impl_->given = schedule;
}

TrackSummary Tracker::Run(FrameSource& source, const Sink& sink, const std::atomic<bool>* cancel) {
  const TrackerOptions& o = impl_->o;
  const bool live = o.mode == "live";
  const auto policy = live ? Queue::Policy::kKeepNewest : Queue::Policy::kBlock;
  Queue q_detect(o.queue_capacity, policy), q_contour(o.queue_capacity, policy), q_edges(o.queue_capacity, policy),
      q_pose(o.queue_capacity, policy);
  // To the outputs' thread, in order; it blocks (never drops: a record lost
  // here would be a gap in the files).
  using Output = std::pair<TrackRecord, cv::Mat>;
  BoundedQueue<Output> q_out(o.output_queue_capacity, BoundedQueue<Output>::Policy::kBlock);
  const Clock::time_point t0 = Clock::now();
  // Each run is a stream of its own: a second pass (or another video) must
  // not compare its first frame with the last one before it.
  impl_->detector->ResetStream();
  auto now_us = [&] { return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t0).count(); };
  std::mutex err_mu;
  std::exception_ptr error;
  std::atomic<bool> stop{false};
  auto fail = [&](std::exception_ptr e) {
    {
      std::lock_guard<std::mutex> lock(err_mu);
      if (!error) error = e;
    }
    stop = true;
    for (Queue* q : {&q_detect, &q_contour, &q_edges, &q_pose}) q->Close();
    q_out.Close();
  };
  int64_t frames_read = 0;
  const double spacing = o.geometry.use_point_spacing ? impl_->detector->point_spacing_mm() : 0.0;
  const WorkingResolution& work = impl_->work;
  const cv::Size input_size = work.input_size(), working_size = work.working_size();

  // Runs `body` on each item of `in`, then passes it to `out`. A throwing
  // body marks the frame failed (it is reported, not lost) and the run goes on.
  auto stage = [&](Queue& in, Queue* out, int slot, const char* name, bool run_on_failed, auto body) {
    return std::thread([&, out, slot, name, run_on_failed, body] {
      try {
        WorkPtr w;
        while (in.Pop(&w)) {
          w->start_us[slot] = now_us();
          if (!w->failed || run_on_failed) {
            try {
              body(*w);
            } catch (const std::exception& e) {
              w->failed = true;
              w->failed_stage = name;
              w->reason = std::string(name) + " failed: " + e.what();
            }
          }
          w->end_us[slot] = now_us();
          if (out && !out->Push(std::move(w))) break;
        }
        if (out) out->Close();
      } catch (...) {
        fail(std::current_exception());
      }
    });
  };

  std::thread capture([&] {
    try {
      const double pace = o.pace_fps;
      SourceFrame f;
      while (!stop && !(cancel && *cancel)) {
        if (!source.Read(&f)) break;
        if (pace > 0) {
          // Deliver frame n at n / pace seconds, as a camera would.
          const auto due = t0 + std::chrono::microseconds(static_cast<int64_t>(1e6 * frames_read / pace));
          std::this_thread::sleep_until(due);
        }
        auto w = std::make_unique<Work>();
        w->frame = f;
        w->frame_id = frames_read++;
        w->capture_us = now_us();
        if (!q_detect.Push(std::move(w))) break;
      }
      q_detect.Close();
    } catch (...) {
      fail(std::current_exception());
    }
  });

  std::thread detect = stage(q_detect, &q_contour, 0, "detect", false, [&](Work& w) {
    const bool right_size = w.frame.bgr.size() == input_size;
    w.scaled = right_size && work.scaled();
    w.bgr = work.Frame(w.frame.bgr);  // another size passes through (and fails below)
    // Module 1 on the frame as it came (its network input is a downscale
    // either way); the geometry on the upscaled one.
    w.detection = impl_->detector->Detect(w.frame.bgr);
    if (w.scaled) w.detection.ToWorking(work);
    w.detection.PresentPoints(&w.geo.points, &w.geo.point_index);
    w.geo.spacing_mm = spacing;
    if (w.detection.NumPresent() == 0) {
      w.failed = true;
      w.failed_stage = "detect";
      w.reason = "no instrument detected";
    } else if (!right_size) {
      w.failed = true;
      w.failed_stage = "detect";
      w.reason = "frame size " + std::to_string(w.frame.bgr.cols) + "x" + std::to_string(w.frame.bgr.rows) +
                 " differs from the calibration's " + std::to_string(input_size.width) + "x" +
                 std::to_string(input_size.height);
    }
  });
  std::thread contour = stage(q_contour, &q_edges, 1, "contour", false, [&](Work& w) {
    if (!GeometryContourStage(w.bgr, ShaftMaskView(w.detection.shaft_mask, w.detection.mask_logits), o.geometry,
                              &w.geo)) {
      w.failed = true;
      w.failed_stage = w.geo.result.failed_stage;
      w.reason = w.geo.result.reason;
    }
  });
  std::thread edges = stage(q_edges, &q_pose, 2, "edges", false, [&](Work& w) {
    w.geo.edge_refiner = impl_->edge_refiner.get();
    w.geo.camera = &impl_->camera;
    if (!GeometryEdgeStage(o.geometry, &w.geo)) {
      w.failed = true;
      w.failed_stage = w.geo.result.failed_stage;
      w.reason = w.geo.result.reason;
    }
  });

  // Last stage: tip + pose, then the temporal rules and the sink, in order.
  TrackSummary summary;
  std::vector<double> latency, t_det, t_con, t_edg, t_pose;
  OneEuro tip_filter(o.filter_min_cutoff_hz, o.filter_beta, o.filter_d_cutoff_hz);
  OneEuro axis_filter(o.filter_min_cutoff_hz, 0.0, o.filter_d_cutoff_hz);
  TrackRecord last_good;
  bool have_last_good = false;
  int64_t since_good = 0;
  // The last pose measured from detected points (unfiltered), for predicting
  // the points of a frame where the detector finds none. Kept on this
  // stage's thread, in frame order, so offline runs are deterministic.
  bool have_measured = false;
  int64_t measured_frame = 0;
  Eigen::Vector3d measured_tip, measured_axis;
  const double predict_spacing_mm = impl_->detector->point_spacing_mm();
  // The incision point, learned from this run's measured poses (frame order,
  // this thread only); its prior sharpens the axis once it is placed. With
  // an earlier pass's schedule, each frame reads its stretch's estimate.
  IncisionSchedule learning(o.geometry.incision);
  const bool use_prior = o.geometry.incision.prior_sigma_deg > 0;
  const IncisionSchedule* given = impl_->given ? &*impl_->given : nullptr;
  std::thread pose = stage(q_pose, nullptr, 3, "pose", true, [&](Work& w) {
    const IncisionEstimator* incision_prior =
        !use_prior ? nullptr : given ? given->For(w.frame_id) : &learning.causal();
    w.geo.incision = incision_prior;
    // The stage may refine runner-up pairs (incision_pair_recheck_cost):
    // with this thread's edge refiner, not the edge thread's.
    w.geo.edge_refiner = impl_->predicted_edge_refiner.get();
    if (!w.failed && !GeometryTipPoseStage(impl_->camera, o.geometry, &w.geo)) {
      w.failed = true;
      w.failed_stage = w.geo.result.failed_stage;
      w.reason = w.geo.result.reason;
    }
    // Here rather than on the edge thread: only failed frames pay, and
    // this thread has an edge refiner of its own.
    if (w.failed && w.failed_stage == "tip" &&
        GeometryReflectRetry(w.bgr, ShaftMaskView(w.detection.shaft_mask, w.detection.mask_logits), impl_->camera,
                             o.geometry, impl_->predicted_edge_refiner.get(), &w.geo)) {
      w.failed = false;
      w.failed_stage.clear();
      w.reason.clear();
      // The outputs show the points the pose came from.
      std::array<ShaftPoint, 5> folded;
      for (size_t i = 0; i < w.geo.points.size(); ++i) {
        folded[w.geo.point_index[i]] = w.detection.points[w.geo.point_index[i]];
        folded[w.geo.point_index[i]].px = w.geo.points[i];
      }
      for (int k = 1; k < 5; ++k) w.detection.points[k] = folded[k];
    }
    bool tracked = false;
    // The detector found no instrument, or one point alone (on real frames
    // mostly a confident point 1 with points 2-5 just under the threshold:
    // models/README.md): the points come from the last measured pose.
    const int present = w.detection.NumPresent();
    int anchor = -1;  // the one detected point the prediction is moved onto
    if (w.failed && w.failed_stage == "detect" && present < 2 && w.bgr.size() == working_size && have_measured &&
        w.frame_id - measured_frame <= o.predict_from_last_pose_frames) {
      GeometryWork g;
      g.incision = incision_prior;
      const PredictedPoints predicted =
          PredictPoints(impl_->camera, working_size, measured_tip, measured_axis, predict_spacing_mm, w.detection);
      g.points = predicted.px;
      g.point_index = predicted.index;
      anchor = predicted.anchor;
      // With nothing detected, the points are the last pose's at a true
      // spacing: the width bound and the pair choice by reprojection apply.
      // Moved onto a detected point they are at no true spacing any more
      // (the shaft pivots about the incision as the tip moves: its image
      // line turns and its spacing changes), so this frame runs as a
      // detected one does: the learned mask bounds the pair's width.
      g.spacing_mm = anchor < 0 ? predicted.spacing_mm : 0.0;
      const ShaftMaskView mask =
          anchor < 0 ? ShaftMaskView() : ShaftMaskView(w.detection.shaft_mask, w.detection.mask_logits);
      // Predicted points are the last pose's, not a measurement: fusing them
      // would pull this pose toward the last one.
      GeometryPipelineOptions predicted_options = o.geometry;
      predicted_options.fuse_points_sigma_px = 0;
      g.edge_refiner = impl_->predicted_edge_refiner.get();
      g.camera = &impl_->camera;
      if (g.points.size() >= 2 && GeometryContourStage(w.bgr, mask, predicted_options, &g) &&
          GeometryEdgeStage(predicted_options, &g) && GeometryTipPoseStage(impl_->camera, predicted_options, &g)) {
        w.geo = std::move(g);
        w.failed = false;
        tracked = true;
      }
    }
    w.end_us[3] = now_us();
    TrackRecord r;
    r.frame_id = w.frame_id;
    r.input_index = w.frame.index;
    r.capture_us = w.capture_us;
    r.input_time_s = w.frame.time_s;
    r.input_sequence = w.frame.sequence;
    r.points = w.detection.points;
    r.instruments = w.detection.NumInstruments();
    r.start_us = w.start_us;
    r.end_us = w.end_us;
    const GeometryResult& g = w.geo.result;
    r.detect_ms = (w.end_us[0] - w.start_us[0]) / 1000.0;
    r.contour_ms = g.contour_ms;
    r.edges_ms = g.edges_ms;
    r.tip_pose_ms = g.tip_ms + g.pose_ms;
    r.point_residual_px = g.point_residual_px;
    if (g.edges.ok) {
      r.has_edges = true;
      r.left = g.edges.left;
      r.right = g.edges.right;
    }
    r.incision_cost = g.pose_incision_cost;  // -1 unless the tip/pose stage computed it
    // What the incision learns from: a measured frame's pose without the
    // prior, whether the frame keeps a pose or it was withheld for its fit to
    // the incision (GeometryResult::pose_without_prior); never predicted points.
    if (!tracked && use_prior && !given && g.pose_without_prior.ok)
      learning.Add(w.frame_id, g.pose_without_prior.tip_in_cam_mm, g.pose_without_prior.axis_in_cam);
    if (!w.failed && g.ok) {
      r.status = tracked ? "tracked" : "ok";
      if (tracked && anchor < 0)
        r.reason = "no instrument detected: points predicted from the pose of frame " + std::to_string(measured_frame);
      else if (tracked)
        r.reason = "only point " + std::to_string(anchor + 1) +
                   " detected: the others predicted from the pose of frame " + std::to_string(measured_frame) +
                   ", moved onto it";
      else {
        have_measured = true;
        measured_frame = w.frame_id;
        measured_tip = g.pose.tip_in_cam_mm;
        measured_axis = g.pose.axis_in_cam;
      }
      r.has_pose = true;
      r.incision_prior = g.incision_prior_used;
      r.points_reflected = g.points_reflected;
      r.pair_by_incision = g.pair_chosen_by_incision;
      r.faint_edges = g.faint_edges;
      r.tip_in_cam_mm = g.pose.tip_in_cam_mm;
      r.axis_in_cam = g.pose.axis_in_cam;
      r.junction_px = g.tip.junction_px;
      double c = 0;
      int n = 0;
      for (const auto& p : w.detection.points)
        if (p.present) c += p.confidence, ++n;
      r.confidence = n ? c / n : 0;
      if (o.filter) {
        const double t = w.frame.time_s > 0 || w.frame.index == 0 ? w.frame.time_s : w.capture_us * 1e-6;
        r.tip_in_cam_mm = tip_filter.Filter(r.tip_in_cam_mm, t);
        r.axis_in_cam = axis_filter.Filter(r.axis_in_cam, t).normalized();
      }
      last_good = r;
      have_last_good = true;
      since_good = 0;
    } else {
      r.status = w.failed_stage == "detect" && w.detection.NumPresent() == 0 ? "no_tool" : "no_pose";
      r.reason = w.reason.empty() ? g.reason : w.reason;
      summary.frames_rejected_by_incision += g.rejected_by_incision && !tracked;
      ++since_good;
      if (have_last_good && since_good <= o.hold_last_good_frames) {
        r.status = "held";
        r.has_pose = true;
        r.tip_in_cam_mm = last_good.tip_in_cam_mm;
        r.axis_in_cam = last_good.axis_in_cam;
        r.reason += " (holding the pose of frame " + std::to_string(last_good.frame_id) + ")";
      } else if (o.filter) {
        tip_filter.Reset();
        axis_filter.Reset();
      }
    }
    if (w.scaled) {
      // Outputs in the input's pixels.
      for (ShaftPoint& p : r.points) p.px = work.ToInput(p.px);
      for (ImageSegment* s : {&r.left, &r.right}) s->tip_px = work.ToInput(s->tip_px), s->base_px = work.ToInput(s->base_px);
      r.junction_px = work.ToInput(r.junction_px);
      if (r.point_residual_px > 0) r.point_residual_px /= work.scale_x();
    }
    if (r.has_pose && r.tip_in_cam_mm.z() > 1) {
      r.tip_px = impl_->input_camera.Project(r.tip_in_cam_mm);
      r.has_tip_px = true;
    }
    if (r.has_pose) {
      const CameraModel& cam = impl_->input_camera;
      r.pose_points_px =
          AxisPointsPx(cam, cv::Size(cam.width(), cam.height()), r.tip_in_cam_mm, r.axis_in_cam, predict_spacing_mm);
    }
    if (r.instruments > 1) {
      const cv::Point2d q = w.scaled ? work.ToInput(w.detection.other_tips.front().px) : w.detection.other_tips.front().px;
      char note[160];
      std::snprintf(note, sizeof(note), "%d instruments in view: tracking the one with the most confident tip (another tip at %.0f, %.0f px)",
                    r.instruments, q.x, q.y);
      r.reason = r.reason.empty() ? note : r.reason + "; " + note;
      ++summary.frames_with_several_instruments;
    }
    r.latency_ms = (now_us() - w.capture_us) / 1000.0;
    ++summary.frames_processed;
    summary.frames_with_pose += r.status == "ok" || r.status == "tracked";
    summary.frames_tracked += r.status == "tracked";
    summary.frames_with_incision_prior += r.incision_prior;
    summary.frames_points_reflected += r.status == "ok" && r.points_reflected;
    summary.frames_pair_by_incision += r.status == "ok" && r.pair_by_incision;
    summary.frames_faint_edges += r.status == "ok" && r.faint_edges;
    summary.frames_held += r.status == "held";
    latency.push_back(r.latency_ms);
    t_det.push_back(r.detect_ms);
    if (r.contour_ms > 0) t_con.push_back(r.contour_ms);
    if (r.edges_ms > 0) t_edg.push_back(r.edges_ms);
    if (r.tip_pose_ms > 0) t_pose.push_back(r.tip_pose_ms);
    if (sink) q_out.Push({std::move(r), w.frame.bgr});
  });
  std::thread output([&] {
    Output item;
    while (q_out.Pop(&item)) {
      try {
        sink(item.first, item.second);
      } catch (...) {
        fail(std::current_exception());
        break;
      }
    }
  });

  capture.join();
  detect.join();
  contour.join();
  edges.join();
  pose.join();
  q_out.Close();  // the outputs drain what is left
  output.join();
  if (error) std::rethrow_exception(error);
  summary.elapsed_s = std::chrono::duration<double>(Clock::now() - t0).count();
  summary.frames_read = frames_read;
  summary.frames_detector_rechecked = impl_->detector->rechecked_frames();
  summary.dropped_per_queue = {q_detect.drops(), q_contour.drops(), q_edges.drops(), q_pose.drops()};
  for (int64_t d : summary.dropped_per_queue) summary.frames_dropped += d;
  summary.unreadable_frames = source.unreadable_frames();
  summary.end_reason = (cancel && *cancel) ? "interrupted" : source.end_reason();
  summary.input_size = work.input_size();
  summary.working_size = work.working_size();
  summary.edge_refiner_model = impl_->edge_refiner ? impl_->edge_refiner->path() : "none";
  learning.Finish();
  // The incision reported: this run's last estimate, or the given
  // schedule's for the last frame.
  const IncisionEstimator* last = given ? given->For(std::numeric_limits<int64_t>::max()) : &learning.causal();
  summary.has_incision = last && last->has_estimate();
  if (summary.has_incision) summary.incision_in_cam_mm = last->incision_in_cam_mm();
  summary.incision_from_earlier_pass = given != nullptr;
  summary.incision_stretches = given ? given->stretches() : learning.stretches();
  summary.incision_fits_too_spread = learning.causal().fits_too_spread();
  summary.incision_spread_deg = learning.causal().residual_deg();
  if (!given) impl_->learned = std::move(learning);
  summary.fps = summary.elapsed_s > 0 ? summary.frames_processed / summary.elapsed_s : 0;
  summary.latency_p50_ms = Quantile(latency, 0.5, 0.0);
  summary.latency_p95_ms = Quantile(latency, 0.95, 0.0);
  summary.detect_ms = Median(t_det, 0.0);
  summary.contour_ms = Median(t_con, 0.0);
  summary.edges_ms = Median(t_edg, 0.0);
  summary.tip_pose_ms = Median(t_pose, 0.0);
  return summary;
}

}  // namespace lapose
