// What the tracker writes: per-frame rows as CSV or JSON Lines (to a file or
// stdout), and the overlay drawn on a frame (points, edge lines, junction,
// projected axis, HUD). Column meanings: docs/tracker.md.
#pragma once

#include <chrono>
#include <cstdio>
#include <deque>
#include <string>
#include <vector>

#include "lapose/camera/camera.h"
#include "lapose/pose_estimation/depth_smoothing.h"
#include "lapose/tracker/tracker.h"

namespace lapose {

class TrackWriter {
 public:
  // `path` "-" = stdout; format "csv" or "jsonl" ("auto": by extension).
  // Throws InputError if the file cannot be created.
  TrackWriter(const std::string& path, const std::string& format);
  ~TrackWriter();
  TrackWriter(const TrackWriter&) = delete;
  TrackWriter& operator=(const TrackWriter&) = delete;
  void Write(const TrackRecord& r);
  void Flush();

 private:
  std::FILE* f_ = nullptr;
  bool owns_ = false, csv_ = true;
  std::string path_;
};

// The CSV header and one row, exposed for tests and for `lapose demo`.
std::string TrackCsvHeader();
std::string TrackCsvRow(const TrackRecord& r);
std::string TrackJsonLine(const TrackRecord& r);

// Draws the record on `img` (the frame it was computed from).
void DrawTrackOverlay(cv::Mat& img, const TrackRecord& r, const CameraModel& camera, double fps, double shaft_radius_mm);

// Depth smoothing of the tracker's output (pose_estimation/
// depth_smoothing.h, `lapose track --smooth-depth-s`): holds each record, and
// its frame, until every record within its window has arrived, then passes
// it on with its tip moved along its ray (status ok or tracked; held and
// absent poses pass unchanged). Records must come in frame order with
// increasing input_time_s. Finish() passes on the rest at the end. Live,
// every output waits for the window's right half: output_delays_ms() is
// that wait per record, measured (on top of the tracker's own latency).
class DepthSmoothingSink {
 public:
  DepthSmoothingSink(const DepthSmoothingOptions& options, Tracker::Sink next);
  void operator()(const TrackRecord& r, const cv::Mat& bgr);
  void Finish();
  int64_t frames_smoothed() const { return smoothed_; }
  const std::vector<double>& output_delays_ms() const { return delays_ms_; }

 private:
  void Emit();
  DepthSmoothingOptions o_;
  Tracker::Sink next_;
  std::deque<TrackRecord> records_;
  std::deque<cv::Mat> frames_;
  std::deque<DepthSample> samples_;
  std::deque<std::chrono::steady_clock::time_point> arrived_;
  std::vector<double> delays_ms_;
  size_t first_pending_ = 0;  // records_[0, first_pending_) were passed on (kept as the window's left side)
  int64_t smoothed_ = 0;
};

}  // namespace lapose
