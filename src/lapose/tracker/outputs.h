// What the tracker writes: per-frame rows as CSV or JSON Lines (to a file or
// stdout), and the overlay drawn on a frame (points, edge lines, junction,
// projected axis, HUD). Column meanings: docs/tracker.md.
#pragma once

#include <cstdio>
#include <string>

#include "lapose/camera/camera.h"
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

}  // namespace lapose
