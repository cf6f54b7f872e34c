// Where the tracker's frames come from: a video file (whatever OpenCV/FFmpeg
// reads), a camera (V4L2 index "0" or a /dev/video path), a folder of images,
// a lapose dataset folder, or frames already in memory (benchmarks, tests).
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

namespace lapose {

struct SourceFrame {
  cv::Mat bgr;
  int64_t index = 0;     // position in the input (0-based), gaps = unreadable frames
  double time_s = 0.0;   // position in the input's own time line
  std::string name;      // file name for image folders and datasets
  // Continuous stretch of the input this frame belongs to: a dataset's
  // sequence (its frames follow each other without motion between two
  // sequences); 0 for videos, cameras and image folders.
  int64_t sequence = 0;
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // Next frame; false at the end of the input (or when a camera is gone).
  // Unreadable frames are skipped and counted, never returned empty.
  virtual bool Read(SourceFrame* frame) = 0;
  virtual double fps() const = 0;      // nominal; 0 when unknown
  virtual int64_t frame_count() const { return 0; }  // frames in the input; 0 when unknown (cameras)
  virtual bool is_camera() const { return false; }
  virtual std::string Describe() const = 0;
  int64_t unreadable_frames() const { return unreadable_; }
  // Set when the input ended early or a camera stopped delivering.
  const std::string& end_reason() const { return end_reason_; }

 protected:
  int64_t unreadable_ = 0;
  std::string end_reason_;
};

// `spec`: video path, camera index or /dev/videoN, image folder, dataset
// folder (then `dataset_camera` picks the scope). Throws InputError on
// anything that cannot be opened, saying what was tried.
std::unique_ptr<FrameSource> OpenFrameSource(const std::string& spec, int dataset_camera = 0);

// An opened capture read as a live camera: empty grabs are counted and
// retried, and a run of 30 of them (the camera was unplugged) ends the input
// with the reason "the camera stopped delivering frames". OpenFrameSource
// uses it for V4L2 devices; tests give it a video file, whose end looks to
// it exactly like a camera that vanished.
std::unique_ptr<FrameSource> CameraFrameSource(cv::VideoCapture capture, const std::string& what);

// Frames in memory, replayed `loops` times (benchmarks).
std::unique_ptr<FrameSource> MemoryFrameSource(std::vector<cv::Mat> frames, double fps, int loops = 1);

}  // namespace lapose
