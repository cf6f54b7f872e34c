// lapose track, lapose demo, lapose bench: the tracker's commands.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <thread>
#include <opencv2/highgui.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "exe/cli.h"
#include "exe/commands.h"
#include "lapose/dataset/dataset.h"
#include "lapose/eval/plots.h"
#include "lapose/metrics/metrics.h"
#include "lapose/synth/generator.h"
#include "lapose/tracker/frame_source.h"
#include "lapose/util/progress.h"
#include "lapose/tracker/igtl_server.h"
#include "lapose/tracker/outputs.h"
#include "lapose/tracker/tracker.h"
#include "lapose/util/config.h"
#include "lapose/util/error.h"
#include "lapose/util/stats.h"

namespace lapose {
namespace fs = std::filesystem;
namespace {

struct TrackOutputs {
  std::string csv, jsonl, overlay;
  bool show = false;
  int igtl_port = -1;  // -1: no OpenIGTLink server
  std::string igtl_bind = "127.0.0.1";
};

// Everything the sink does per record: files, overlay video, preview window.
class OutputSink {
 public:
  OutputSink(const TrackOutputs& o, const CameraModel& camera, double fps, double shaft_radius_mm)
      : camera_(camera), fps_(fps > 0 ? fps : 30.0), radius_(shaft_radius_mm), show_(o.show) {
    if (!o.csv.empty()) csv_ = std::make_unique<TrackWriter>(o.csv, "csv");
    if (!o.jsonl.empty()) jsonl_ = std::make_unique<TrackWriter>(o.jsonl, "jsonl");
    overlay_path_ = o.overlay;
    // Opened now, at the calibration's size (the tracker takes no other), so
    // that the encoder's start-up is not spent inside the first frames.
    if (!overlay_path_.empty()) OpenOverlay(cv::Size(camera.width(), camera.height()));
    if (o.igtl_port >= 0) {
      IgtlServerOptions io;
      io.port = o.igtl_port;
      io.bind_address = o.igtl_bind;
      igtl_ = std::make_unique<IgtlServer>(io);
      std::fprintf(stderr, "track: OpenIGTLink TRANSFORM '%s' on %s:%d\n", io.device_name.c_str(), io.bind_address.c_str(),
                   igtl_->port());
    }
    if (show_ && !std::getenv("DISPLAY") && !std::getenv("WAYLAND_DISPLAY")) {
      std::fprintf(stderr, "track: --show ignored: no display (DISPLAY is not set)\n");
      show_ = false;
    }
  }
  void operator()(const TrackRecord& r, const cv::Mat& bgr) {
    if (csv_) csv_->Write(r);
    if (jsonl_) jsonl_->Write(r);
    // Only poses computed for this frame are streamed (not held ones).
    if (igtl_ && r.status == "ok") igtl_->SendPose(r.tip_in_cam_mm, r.axis_in_cam, r.capture_us * 1e-6);
    // Output rate over the last second, for the HUD.
    times_.push_back(r.capture_us);
    while (times_.size() > 1 && times_.back() - times_.front() > 1000000) times_.erase(times_.begin());
    const double rate = times_.size() > 1 ? 1e6 * (times_.size() - 1) / (times_.back() - times_.front()) : 0.0;
    if (overlay_path_.empty() && !show_) return;
    cv::Mat img = bgr.clone();
    DrawTrackOverlay(img, r, camera_, rate, radius_);
    if (!overlay_path_.empty()) {
      if (!video_.isOpened()) OpenOverlay(img.size());
      if (img.size() != size_) cv::resize(img, img, size_);  // the input changed its frame size
      video_.write(img);
    }
    if (show_) {
      cv::imshow("lapose track", img);
      if ((cv::waitKey(1) & 0xff) == 27) CancelFlag() = true;  // Esc stops, like Ctrl-C
    }
  }
  void Close() {
    if (csv_) csv_->Flush();
    if (jsonl_) jsonl_->Flush();
    video_.release();
  }

 private:
  void OpenOverlay(cv::Size size) {
    video_.open(overlay_path_, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps_, size);
    if (!video_.isOpened())
      throw InputError("cannot write the overlay video '" + overlay_path_ + "' (is its folder there and writable?)");
    size_ = size;
  }
  CameraModel camera_;
  double fps_, radius_;
  bool show_;
  std::unique_ptr<TrackWriter> csv_, jsonl_;
  std::unique_ptr<IgtlServer> igtl_;
  std::string overlay_path_;
  cv::VideoWriter video_;
  cv::Size size_;
  std::vector<int64_t> times_;
};

void PrintSummary(const TrackSummary& s, const char* who) {
  std::fprintf(stderr,
               "%s: frames read %lld, processed %lld, dropped %lld, with pose %lld (tracked %lld), held %lld, unreadable %lld\n"
               "%s: %.1f fps over %.1f s; latency p50 %.1f ms, p95 %.1f ms; stage medians (ms): detect %.2f, "
               "contour %.2f, edges %.2f, tip+pose %.2f\n",
               who, static_cast<long long>(s.frames_read), static_cast<long long>(s.frames_processed),
               static_cast<long long>(s.frames_dropped), static_cast<long long>(s.frames_with_pose),
               static_cast<long long>(s.frames_tracked), static_cast<long long>(s.frames_held), static_cast<long long>(s.unreadable_frames), who, s.fps,
               s.elapsed_s, s.latency_p50_ms, s.latency_p95_ms, s.detect_ms, s.contour_ms, s.edges_ms, s.tip_pose_ms);
  if (s.frames_with_several_instruments > 0)
    std::fprintf(stderr, "%s: %lld frames had more than one instrument in view; each tracked the one with the most "
                 "confident tip (see the reason column)\n",
                 who, static_cast<long long>(s.frames_with_several_instruments));
  if (s.frames_rejected_by_incision > 0)
    std::fprintf(stderr, "%s: %lld poses withheld: their edge pair fitted the incision at a cost over "
                 "max_pose_incision_cost (the reason column says which)\n",
                 who, static_cast<long long>(s.frames_rejected_by_incision));
  if (s.working_size != s.input_size)
    std::fprintf(stderr, "%s: %dx%d frames upscaled to %dx%d for the pipeline (--min-working-width; outputs in the "
                 "frames' own pixels); edge refiner %s\n",
                 who, s.input_size.width, s.input_size.height, s.working_size.width, s.working_size.height,
                 s.edge_refiner_model.c_str());
  if (!s.end_reason.empty()) std::fprintf(stderr, "%s: input ended: %s\n", who, s.end_reason.c_str());
}

// Flags shared by track and bench for the modules.
void AddModuleFlags(CLI::App& app, TrackerOptions* o, std::string* contour) {
  app.add_option("--min-working-width", o->min_working_width_px,
                 "frames narrower than this (px) are upscaled to it for the pipeline, which was tuned on 1080p "
                 "(640x360 frames: 27 mm -> 1.3 mm depth error); 0: never")
      ->capture_default_str();
  app.add_option("--detector", o->detector.model, "model: 'model' (the shipped one) or PATH.onnx")->capture_default_str();
  AddDetectorFormatFlags(app, &o->detector);
  AddRefinerFlags(app, &o->detector);
  AddEdgeRefinerFlags(app, &o->geometry.edge_refiner);
  AddTipFlags(app, &o->geometry.tip);
  AddReflectRetryFlag(app, &o->geometry.reflect_retry);
  AddDetectorInputFlag(app, &o->detector);
  AddOrientFlag(app, &o->detector);
  AddOffsetsFlag(app, &o->detector);
  app.add_option("--confidence-threshold", o->detector.confidence_threshold,
                 "minimum point confidence (0: the model's default)")
      ->capture_default_str();
  app.add_option("--detector-threads", o->detector.threads,
                 "OpenCV worker threads, process-wide (1: OpenCV calls stay on their stage's thread and the pipeline's "
                 "stages share the cores; 0: OpenCV's default)")
      ->capture_default_str();
  app.add_option("--contour", *contour, "canny_chroma, segmentation (the detector's mask), canny_fast or canny_paper")
      ->capture_default_str();
  app.add_option("--theta-step-deg", o->geometry.edges.theta_rotate_step_deg, "Algorithm 1 θ_rotate-step (deg)")
      ->capture_default_str();
  app.add_option("--lambda-step-px", o->geometry.edges.lambda_shift_step_px, "Algorithm 1 λ_shift-step (px)")
      ->capture_default_str();
  app.add_option("--shaft-radius-mm", o->geometry.pose.shaft_radius_mm, "shaft radius (mm)")->capture_default_str();
  app.add_flag("--use-point-spacing", o->geometry.use_point_spacing,
               "use the points' axial spacing (for a detector that places points 2-5 at their true distances)");
}

// The default tracker: the learned detector's points, the chroma Canny
// contour, the fast approximate Algorithm 1 with sub-pixel refinement. The
// shipped model's points 2-5 sit on the midline but not at their true axial
// distances, so their spacing is not used; and its mask is not yet precise
// enough for the segmentation contour (measured: models/README.md).
TrackerOptions DefaultTrackerOptions() {
  TrackerOptions o;
  o.geometry.contour.variant = ContourVariant::kCannyChroma;
  o.geometry.edges.impl = EdgeSearchImpl::kMap;
  o.geometry.use_point_spacing = false;
  // One OpenCV thread: the network is too small for OpenCV's parallel_for to
  // pay on two cores (8.0 vs 8.1 ms with 1 and 2), and the pipeline already
  // keeps both cores busy with its stages. Measured with lapose bench, four
  // interleaved pairs: offline 59-74 fps (median 69.5) against 57-66 (62),
  // live latency p50 22.7 against 23.8 ms (median).
  o.detector.threads = 1;
  return o;
}

// The reference paper's configuration: full-frame Canny variant, literal
// Algorithm 1, edges as found (no pairing, mirror rule or refinement, no
// learned edge refiner, no rim fit at the tip).
TrackerOptions PaperTrackerOptions() {
  TrackerOptions o;
  o.geometry.contour.variant = ContourVariant::kCannyPaper;
  o.geometry.edges.impl = EdgeSearchImpl::kLiteral;
  o.geometry.edges.pair_by_symmetry = false;
  o.geometry.edges.weak_side_ratio = 0;
  o.geometry.edges.subpixel_refine = false;
  o.geometry.edges.ramp_foot_min_rise = 0;
  o.geometry.edges.polarity_filter = false;
  o.geometry.choose_pair_by_points = false;
  o.geometry.edge_refiner.model = "none";
  o.geometry.tip.rim_fit = false;
  return o;
}

}  // namespace

int RunTrack(int argc, char** argv) {
  CLI::App app("Track the instrument's tooltip in 3D from scope video: a video file, a camera (V4L2 index or "
               "/dev/videoN), an image folder or a lapose dataset. Writes per-frame poses as CSV and/or JSON Lines, "
               "an overlay video, and prints a summary (docs/tracker.md).",
               "lapose track");
  TrackerOptions o = DefaultTrackerOptions();
  std::string input, camera_yaml, config, print_config, summary_path, contour = "canny_chroma";
  TrackOutputs out;
  int dataset_camera = 0;
  bool quiet = false;
  app.add_option("--input", input, "video file, camera index or /dev/videoN, image folder, or dataset folder");
  app.add_option("--camera", camera_yaml, "OpenCV calibration YAML of the scope (needed for 3D; a dataset has its own)");
  app.add_option("--dataset-camera", dataset_camera, "scope of a dataset input")->capture_default_str();
  app.add_option("--config", config, "YAML or JSON tracker options (see --print-config)")->check(CLI::ExistingFile);
  app.add_option("--print-config", print_config, "print the effective options as yaml or json and exit")
      ->expected(0, 1)
      ->default_str("yaml");
  app.add_option("--csv", out.csv, "per-frame poses as CSV ('-': stdout)");
  app.add_option("--jsonl", out.jsonl, "per-frame poses as JSON Lines ('-': stdout)");
  app.add_option("--overlay", out.overlay, "overlay video (.mp4) with points, edges, axis and a HUD");
  app.add_option("--summary", summary_path, "write the run's summary as JSON");
  app.add_option("--mode", o.mode, "live (drop frames to stay current) or offline (every frame)")->capture_default_str();
  app.add_option("--pace-fps", o.pace_fps,
                 "replay a file at this rate (live mode default: the file's fps; 0 = as fast as read)");
  app.add_option("--queue-capacity", o.queue_capacity, "frames per queue between stages")->capture_default_str();
  app.add_option("--predict-frames", o.predict_from_last_pose_frames,
                 "where the detector finds no instrument or one point alone, predict the points from the last pose "
                 "(moved onto that point) for up to N frames and measure the pose around them (status 'tracked'; 0: off)")
      ->capture_default_str();
  app.add_option("--hold-frames", o.hold_last_good_frames, "repeat the last good pose (flagged 'held') for N frames")
      ->capture_default_str();
  bool two_pass = false;
  app.add_flag("--two-pass", two_pass,
               "recordings: read the input twice, learning the incision in the first pass, so that every frame, the "
               "first ones too, is fused with the estimate from its whole stretch (offline mode; twice the time)");
  DepthSmoothingOptions smoothing;
  AddDepthSmoothingFlags(app, &smoothing);
  app.add_flag("--filter", o.filter, "One-Euro filter on tip and axis (off by default)");
  app.add_flag("--show", out.show, "live preview window (needs a display)");
  app.add_option("--igtl-port", out.igtl_port,
                 "stream TRANSFORM messages over OpenIGTLink on this port (18944 is the usual; 3D Slicer, PLUS)");
  app.add_option("--igtl-bind", out.igtl_bind, "address to listen on (0.0.0.0: every interface)")->capture_default_str();
  app.add_flag("--quiet", quiet, "no summary on stderr");
  AddModuleFlags(app, &o, &contour);
  bool exit_now;
  const int rc = ParseOrExit(app, argc, argv, &exit_now);
  if (exit_now) return rc;
  if (!config.empty()) o.UpdateFromJson(LoadConfigFile(config), "config '" + config + "'");
  ApplyEdgeRefinerFlags(app, &o.geometry.edge_refiner);
  if (app.count("--contour") || config.empty()) o.geometry.contour.variant = ParseContourVariant(contour);
  o.geometry.ApplyContourDefaults();
  if (app.count("--print-config")) {
    o.Check();
    if (print_config == "json") std::cout << o.ToJson().dump(2) << "\n";
    else std::cout << "# lapose track options (lapose " << LAPOSE_VERSION << ")\n" << ToYaml(o.ToJson());
    return 0;
  }
  if (input.empty()) throw InputError("--input is required (video file, camera index, image folder or dataset)");
  if (out.csv.empty() && out.jsonl.empty() && out.overlay.empty() && !out.show)
    out.csv = "-";  // something must come out: poses on stdout
  if (two_pass) {
    if (app.count("--mode") && o.mode != "offline")
      throw InputError("--two-pass reads the input twice and processes every frame: use --mode offline (or leave "
                       "--mode out)");
    if (o.geometry.incision.prior_sigma_deg <= 0)
      throw InputError("--two-pass only changes the incision prior, which is off (incision.prior_sigma_deg 0)");
    o.mode = "offline";
  }
  smoothing.Check();
  const bool smooth = smoothing.half_window_s > 0;
  auto source = OpenFrameSource(input, dataset_camera);
  if (two_pass && source->is_camera())
    throw InputError("--two-pass needs a recording (video file, image folder or dataset): a camera cannot be read twice");
  if (smooth && !(source->fps() > 0))
    throw InputError("--smooth-depth-s: '" + input + "' reports no frame rate, so its frames have no times to "
                     "window by; convert it to a video with a frame rate (e.g. ffmpeg -r 30)");
  CameraModel camera;
  const bool is_dataset = fs::is_directory(input) && fs::exists(fs::path(input) / "manifest.json");
  if (!camera_yaml.empty()) {
    camera = CameraModel::Load(camera_yaml);
  } else if (is_dataset) {
    camera = Dataset::Open(input).cameras().at(dataset_camera);
  } else {
    throw InputError("--camera CALIB.yaml is required for 3D poses from '" + input +
                     "' (make one with lapose calibrate, or use OpenCV's calibration sample)");
  }
  if (o.mode == "live" && !source->is_camera() && !app.count("--pace-fps") && !app.count("--config"))
    o.pace_fps = source->fps() > 0 ? source->fps() : 30.0;
  Tracker tracker(o, camera);
  OutputSink sink(out, camera, source->fps(), o.geometry.pose.shaft_radius_mm);
  InstallCancelHandler();
  if (two_pass) {
    // Pass 1: the same pipeline, its outputs discarded; only the incision
    // it learns is kept. Then the input is opened afresh for pass 2.
    if (!quiet) std::fprintf(stderr, "track: pass 1 of 2 (learning the incision): %s\n", source->Describe().c_str());
    Progress progress("track pass 1", source->frame_count(), !quiet);
    int64_t done = 0;
    const TrackSummary first =
        tracker.Run(*source, [&](const TrackRecord&, const cv::Mat&) { progress.Update(++done); }, &CancelFlag());
    progress.Finish();
    if (CancelFlag()) return 130;
    tracker.UseIncision(tracker.learned_incision());
    if (!quiet)
      std::fprintf(stderr, "track: incision %s after %lld frames (%d stretch%s); pass 2 of 2\n",
                   first.has_incision ? "placed" : "not placed", static_cast<long long>(first.frames_processed),
                   tracker.learned_incision().stretches(), tracker.learned_incision().stretches() == 1 ? "" : "es");
    source = OpenFrameSource(input, dataset_camera);
  }
  if (!quiet) std::fprintf(stderr, "track: %s, %s mode\n", source->Describe().c_str(), o.mode.c_str());
  std::unique_ptr<DepthSmoothingSink> smoother;
  if (smooth)
    smoother = std::make_unique<DepthSmoothingSink>(smoothing, [&](const TrackRecord& r, const cv::Mat& bgr) { sink(r, bgr); });
  const TrackSummary s = tracker.Run(
      *source,
      [&](const TrackRecord& r, const cv::Mat& bgr) {
        if (smoother) (*smoother)(r, bgr);
        else sink(r, bgr);
      },
      &CancelFlag());
  if (smoother) smoother->Finish();
  sink.Close();
  if (!quiet) PrintSummary(s, "track");
  Json summary_json = s.ToJson();
  if (smoother) {
    const double delay_p50 = Quantile(smoother->output_delays_ms(), 0.5, 0.0);
    const double delay_p95 = Quantile(smoother->output_delays_ms(), 0.95, 0.0);
    if (!quiet)
      std::fprintf(stderr, "track: depth smoothed over +-%.3g s on %lld frames; outputs delayed by it: p50 %.1f ms, "
                   "p95 %.1f ms\n", smoothing.half_window_s, static_cast<long long>(smoother->frames_smoothed()),
                   delay_p50, delay_p95);
    summary_json["depth_smoothing"] = {{"half_window_s", smoothing.half_window_s},
                                       {"max_step_mm", smoothing.max_step_mm},
                                       {"frames_smoothed", smoother->frames_smoothed()},
                                       {"output_delay_ms_p50", delay_p50},
                                       {"output_delay_ms_p95", delay_p95}};
  }
  if (!summary_path.empty()) WriteFileAtomically(summary_path, summary_json.dump(2) + "\n");
  return CancelFlag() ? 130 : 0;
}

int RunDemo(int argc, char** argv) {
  CLI::App app("The main job, end to end: generate a short synthetic box-trainer video with exact ground truth, "
               "track it in live mode with the shipped model, and compare the estimate with the truth.",
               "lapose demo");
  std::string out = "lapose-demo";
  int frames = 150;
  app.add_option("--out", out, "output folder")->capture_default_str();
  app.add_option("--frames", frames, "frames of video (30 fps)")->capture_default_str();
  bool exit_now;
  const int rc = ParseOrExit(app, argc, argv, &exit_now);
  if (exit_now) return rc;
  if (frames < 10) throw InputError("--frames must be at least 10");
  InstallCancelHandler();
  // 1. The video: one scope, the paper's suturing-pad phantom, a spiral path.
  GeneratorOptions g;
  g.frames = frames;
  g.seed = 2027;
  g.sequence_frames = frames;
  g.scopes.resize(1);
  g.scopes[0].circular_field_probability = 0;
  g.appearance.backgrounds = {"suturing_pad"};
  g.appearance.paths = {"spiral"};
  g.output.write_video = true;
  g.output.write_yolo = false;
  const fs::path data = fs::path(out) / "dataset";
  std::fprintf(stderr, "demo: 1/3 rendering %d frames of box-trainer video\n", frames);
  const GenerateReport gr = GenerateDataset(g, data.string(), true, true, &CancelFlag());
  if (!gr.complete) return 130;
  const Dataset ds = Dataset::Open(data.string());
  const std::string video = (data / "video" / "cam0.mp4").string();
  // 2. Track the video file as a live camera: paced at 30 fps, keep-newest queues.
  std::fprintf(stderr, "demo: 2/3 tracking %s in live mode (paced at %.0f fps)\n", video.c_str(), g.fps);
  TrackerOptions o = DefaultTrackerOptions();
  o.pace_fps = g.fps;
  o.geometry.pose.shaft_radius_mm = g.tool.shaft_radius_mm;
  auto source = OpenFrameSource(video);
  Tracker tracker(o, ds.cameras()[0]);
  TrackOutputs outs;
  outs.csv = (fs::path(out) / "poses.csv").string();
  outs.overlay = (fs::path(out) / "overlay.mp4").string();
  OutputSink sink(outs, ds.cameras()[0], g.fps, o.geometry.pose.shaft_radius_mm);
  std::vector<TrackRecord> records;
  const TrackSummary s = tracker.Run(
      *source,
      [&](const TrackRecord& r, const cv::Mat& bgr) {
        sink(r, bgr);
        records.push_back(r);
      },
      &CancelFlag());
  sink.Close();
  PrintSummary(s, "demo");
  // 3. Against the ground truth (frame n of the video = row n of scope 0).
  std::vector<const GroundTruthRow*> gt(frames, nullptr);
  for (const auto& r : ds.rows())
    if (r.camera == 0 && r.frame < frames) gt[r.frame] = &r;
  std::vector<double> ex, ey, ez, eo;
  for (const auto& r : records) {
    if (r.status != "ok" || r.input_index < 0 || r.input_index >= frames || !gt[r.input_index]) continue;
    const Eigen::Vector3d d = (r.tip_in_cam_mm - gt[r.input_index]->tip_in_cam_mm).cwiseAbs();
    ex.push_back(d.x());
    ey.push_back(d.y());
    ez.push_back(d.z());
    eo.push_back(std::acos(std::clamp(r.axis_in_cam.dot(gt[r.input_index]->axis_in_cam), -1.0, 1.0)) * 180 / M_PI);
  }
  Json summary = s.ToJson();
  summary["video"] = video;
  summary["frames_compared"] = ex.size();
  summary["error_mm"] = {{"x", {{"mean", Mean(ex)}, {"median", Median(ex)}}},
                         {"y", {{"mean", Mean(ey)}, {"median", Median(ey)}}},
                         {"z", {{"mean", Mean(ez)}, {"median", Median(ez)}}}};
  summary["orientation_error_deg"] = {{"mean", Mean(eo)}, {"median", Median(eo)}};
  WriteFileAtomically((fs::path(out) / "summary.json").string(), summary.dump(2) + "\n");
  std::printf("\nlapose demo: %zu of %lld processed frames with a pose compared with the ground truth\n", ex.size(),
              static_cast<long long>(s.frames_processed));
  std::printf("  tip error (mm)     X %.2f  Y %.2f  Z %.2f   (mean; medians %.2f / %.2f / %.2f)\n", Mean(ex), Mean(ey),
              Mean(ez), Median(ex), Median(ey), Median(ez));
  std::printf("  axis error (deg)   %.2f mean, %.2f median\n", Mean(eo), Median(eo));
  std::printf("  speed              %.1f fps, latency p50 %.1f ms / p95 %.1f ms, %lld frames dropped (live mode)\n",
              s.fps, s.latency_p50_ms, s.latency_p95_ms, static_cast<long long>(s.frames_dropped));
  // 3. The skills report users come for: the tracked run's motion metrics,
  // beside those of its ground truth (lapose metrics poses.csv --ground-truth).
  std::fprintf(stderr, "demo: 3/3 skill metrics of the tracked run beside its ground truth\n");
  MetricsOptions mo;
  mo.Check();
  std::vector<Session> sessions(1);
  sessions[0].label = "demo";
  sessions[0].instruments = LoadPoseFile(outs.csv);
  sessions[0].ground_truth = LoadGroundTruthTrajectory(data.string());
  const int with_metrics = ComputeSessionMetrics(&sessions[0], mo);
  WriteSessionReport(sessions, mo, (fs::path(out) / "report").string());
  const Json truth = ComputeMetrics(sessions[0].ground_truth, mo);
  for (const auto& m : sessions[0].metrics["instruments"]) {
    if (m.contains("error") || truth.contains("error")) {
      std::printf("  skill metrics      none: %s\n",
                  (m.contains("error") ? m : truth)["error"].get<std::string>().c_str());
      continue;
    }
    auto pair = [&](const char* key) { return std::make_pair(m[key].get<double>(), truth[key].get<double>()); };
    const auto [path, path_true] = pair("path_length_mm");
    const auto [speed, speed_true] = pair("mean_speed_mm_s");
    const auto [economy, economy_true] = pair("economy_of_motion");
    std::printf("  skill metrics      path %.0f mm (truth %.0f), mean speed %.1f mm/s (%.1f), economy of motion %.2f "
                "(%.2f): report/report.html\n",
                path, path_true, speed, speed_true, economy, economy_true);
  }
  if (!with_metrics) std::fprintf(stderr, "demo: the tracked run had too little motion for skill metrics\n");
  std::printf("outputs in %s: overlay.mp4, poses.csv, summary.json, report/ (report.html, metrics.json, metrics.csv), "
              "dataset/ (frames + ground truth)\n",
              out.c_str());
  std::printf("next: lapose track --input YOUR_VIDEO.mp4 --camera YOUR_SCOPE.yaml --csv poses.csv --overlay out.mp4\n"
              "      (a recording: add --two-pass --smooth-depth-s 0.1 for the whole run's incision and smoothed depth)\n");
  return CancelFlag() ? 130 : 0;
}

int RunBench(int argc, char** argv) {
  CLI::App app("Tracker throughput and latency at 1920x1080, paper-faithful configuration vs our default, measured "
               "in the same run: offline (every frame, as fast as possible) and live (frames delivered at --live-fps). "
               "Writes DIR/bench.json and DIR/timeline_<config>.png (the paper's Fig. 6).",
               "lapose bench");
  std::string out = "results/bench";
  int frames = 120, paper_frames = 20;
  double live_fps = 30.0;
  TrackerOptions custom = DefaultTrackerOptions();
  std::string contour = "canny_chroma";
  app.add_option("--out", out, "output folder")->capture_default_str();
  app.add_option("--frames", frames, "frames per run for the default configuration")->capture_default_str();
  app.add_option("--paper-frames", paper_frames, "frames for the (slow) paper configuration")->capture_default_str();
  app.add_option("--live-fps", live_fps, "delivery rate in live mode (frames/s)")->capture_default_str();
  AddModuleFlags(app, &custom, &contour);
  bool exit_now;
  const int rc = ParseOrExit(app, argc, argv, &exit_now);
  if (exit_now) return rc;
  if (frames < 10 || paper_frames < 2) throw InputError("--frames must be >= 10 and --paper-frames >= 2");
  ApplyEdgeRefinerFlags(app, &custom.geometry.edge_refiner);
  InstallCancelHandler();
  fs::create_directories(out);
  // Frames: a 1080p box-trainer clip, rendered and encoded once, decoded into memory.
  GeneratorOptions g;
  g.frames = std::max(frames, paper_frames);
  g.seed = 4711;
  g.sequence_frames = g.frames;
  g.scopes.resize(1);
  g.scopes[0].circular_field_probability = 0;
  g.appearance.backgrounds = {"cholecystectomy"};
  g.appearance.paths = {"sinusoid"};
  g.output.write_video = true;
  g.output.write_yolo = false;
  g.output.write_masks = false;
  const fs::path data = fs::path(out) / "clip";
  std::fprintf(stderr, "bench: rendering a %d-frame 1080p clip\n", g.frames);
  if (!GenerateDataset(g, data.string(), true, false, &CancelFlag()).complete) return 130;
  const Dataset ds = Dataset::Open(data.string());
  const CameraModel camera = ds.cameras()[0];
  const std::string video = (data / "video" / "cam0.mp4").string();
  std::vector<cv::Mat> decoded;
  const auto td = std::chrono::steady_clock::now();
  {
    auto src = OpenFrameSource(video);
    SourceFrame f;
    while (src->Read(&f)) decoded.push_back(f.bgr.clone());
  }
  const double decode_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - td).count() / decoded.size();
  custom.geometry.contour.variant = ParseContourVariant(contour);
  custom.geometry.ApplyContourDefaults();
  Json report = {{"machine", {{"cpus", std::thread::hardware_concurrency()}}},
                 {"frame_size", {1920, 1080}},
                 {"decode_ms_per_frame", decode_ms},
                 {"configs", Json::object()}};
  struct Config {
    std::string name;
    TrackerOptions o;
    int n;
  };
  std::vector<Config> configs = {{"paper", PaperTrackerOptions(), paper_frames}, {"default", custom, frames}};
  for (auto& c : configs) {
    Json entry;
    for (const std::string mode : {"offline", "live", "live_from_video"}) {
      if (CancelFlag()) return 130;
      TrackerOptions o = c.o;
      o.mode = mode == "offline" ? "offline" : "live";
      o.pace_fps = mode == "offline" ? 0.0 : live_fps;
      Tracker tracker(o, camera);
      std::vector<cv::Mat> subset(decoded.begin(), decoded.begin() + std::min<size_t>(c.n, decoded.size()));
      std::unique_ptr<FrameSource> src =
          mode == "live_from_video" ? OpenFrameSource(video) : MemoryFrameSource(subset, live_fps);
      std::vector<TrackRecord> recs;
      int64_t limit = c.n;
      std::atomic<bool> stop{false};
      const TrackSummary s = tracker.Run(
          *src,
          [&](const TrackRecord& r, const cv::Mat&) {
            recs.push_back(r);
            if (static_cast<int64_t>(recs.size()) >= limit) stop = true;
          },
          mode == "live_from_video" ? &stop : nullptr);
      std::fprintf(stderr, "bench: %-7s %-15s %6.1f fps  latency p50 %7.1f ms  p95 %7.1f ms  dropped %lld/%lld\n",
                   c.name.c_str(), mode.c_str(), s.fps, s.latency_p50_ms, s.latency_p95_ms,
                   static_cast<long long>(s.frames_dropped), static_cast<long long>(s.frames_read));
      entry[mode] = s.ToJson();
      if (mode == "live") {
        entry["fps"] = s.fps;
        entry["latency_ms"] = {{"p50", s.latency_p50_ms}, {"p95", s.latency_p95_ms}};
        entry["stage_ms"] = {{"detect", s.detect_ms}, {"contour", s.contour_ms}, {"edges", s.edges_ms},
                             {"tip_pose", s.tip_pose_ms}};
      }
      if (mode == "offline") entry["offline_fps"] = s.fps;
      if (mode == "live" && !recs.empty()) {
        // Timeline like the paper's Fig. 6: each frame's stages as bars.
        const int shown = std::min<int>(12, static_cast<int>(recs.size()));
        const int64_t t_begin = recs[recs.size() - shown].capture_us;
        int64_t t_end = t_begin + 1;
        for (size_t i = recs.size() - shown; i < recs.size(); ++i) t_end = std::max(t_end, recs[i].end_us[3]);
        const int W = 1400, row_h = 26, H = 60 + 4 * row_h * 2;
        cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
        const char* names[] = {"detect", "contour", "edges", "tip+pose"};
        const cv::Scalar col[] = {{200, 120, 0}, {0, 160, 0}, {0, 0, 200}, {150, 0, 150}};
        auto X = [&](int64_t t) { return 120 + static_cast<int>((t - t_begin) * (W - 140.0) / (t_end - t_begin)); };
        for (int st = 0; st < 4; ++st)
          cv::putText(img, names[st], cv::Point(8, 50 + st * row_h * 2 + 18), cv::FONT_HERSHEY_SIMPLEX, 0.5,
                      cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
        for (size_t i = recs.size() - shown; i < recs.size(); ++i) {
          const auto& r = recs[i];
          for (int st = 0; st < 4; ++st) {
            if (r.end_us[st] <= 0) continue;
            const int y = 50 + st * row_h * 2 + (i % 2) * row_h / 2;
            cv::rectangle(img, cv::Point(X(r.start_us[st]), y), cv::Point(std::max(X(r.end_us[st]), X(r.start_us[st]) + 1), y + row_h - 6),
                          col[st], cv::FILLED);
            cv::putText(img, std::to_string(r.frame_id), cv::Point(X(r.start_us[st]) + 2, y + row_h - 9),
                        cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
          }
          cv::line(img, cv::Point(X(r.capture_us), 40), cv::Point(X(r.capture_us), H - 5), cv::Scalar(180, 180, 180), 1);
        }
        char title[200];
        std::snprintf(title, sizeof(title), "%s, live at %.0f fps: last %d frames, %.1f ms span (grey: capture)",
                      c.name.c_str(), live_fps, shown, (t_end - t_begin) / 1000.0);
        cv::putText(img, title, cv::Point(8, 24), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
        cv::imwrite((fs::path(out) / ("timeline_" + c.name + ".png")).string(), img);
      }
    }
    report["configs"][c.name] = entry;
  }
  const Json& p = report["configs"]["paper"];
  const Json& d = report["configs"]["default"];
  report["ratio_default_over_paper"] = {
      {"offline_fps", d["offline_fps"].get<double>() / std::max(1e-9, p["offline_fps"].get<double>())},
      {"live_latency_p50", d["latency_ms"]["p50"].get<double>() / std::max(1e-9, p["latency_ms"]["p50"].get<double>())}};
  WriteFileAtomically((fs::path(out) / "bench.json").string(), report.dump(2) + "\n");
  std::printf("bench: default %.1f fps offline, %.1f fps live (p50 %.1f ms, p95 %.1f ms); paper %.2f fps offline; "
              "default/paper offline fps ratio %.1f -> %s/bench.json\n",
              d["offline_fps"].get<double>(), d["fps"].get<double>(), d["latency_ms"]["p50"].get<double>(),
              d["latency_ms"]["p95"].get<double>(), p["offline_fps"].get<double>(),
              report["ratio_default_over_paper"]["offline_fps"].get<double>(), out.c_str());
  return 0;
}

}  // namespace lapose
