#include "lapose/tracker/frame_source.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "lapose/dataset/dataset.h"
#include "lapose/util/error.h"

namespace lapose {
namespace fs = std::filesystem;
namespace {

class VideoSource final : public FrameSource {
 public:
  VideoSource(cv::VideoCapture cap, std::string what, bool camera)
      : cap_(std::move(cap)), what_(std::move(what)), camera_(camera) {
    fps_ = cap_.get(cv::CAP_PROP_FPS);
    if (!(fps_ > 0 && fps_ < 1000)) fps_ = camera_ ? 30.0 : 0.0;
    frame_count_ = camera_ ? -1 : static_cast<int64_t>(cap_.get(cv::CAP_PROP_FRAME_COUNT));
  }
  bool Read(SourceFrame* f) override {
    // A camera may deliver a few empty grabs while it settles or stutters;
    // give up only after a run of them (it was unplugged).
    for (int tries = 0; tries < (camera_ ? 30 : 1); ++tries) {
      cv::Mat m;
      if (cap_.read(m) && !m.empty()) {
        if (m.type() != CV_8UC3) {
          cv::Mat c;
          if (m.channels() == 1) cv::cvtColor(m, c, cv::COLOR_GRAY2BGR);
          else if (m.channels() == 4) cv::cvtColor(m, c, cv::COLOR_BGRA2BGR);
          else { ++unreadable_; continue; }
          m = c;
        }
        f->bgr = m;
        f->index = next_++;
        f->time_s = fps_ > 0 ? f->index / fps_ : 0.0;
        f->name.clear();
        return true;
      }
      if (camera_) ++unreadable_;
    }
    if (camera_) end_reason_ = "the camera stopped delivering frames";
    else if (frame_count_ > 0 && next_ < frame_count_ - 1)
      end_reason_ = "the video ended after " + std::to_string(next_) + " of " + std::to_string(frame_count_) +
                    " frames (truncated or corrupt)";
    return false;
  }
  double fps() const override { return fps_; }
  int64_t frame_count() const override { return frame_count_ > 0 ? frame_count_ : 0; }
  bool is_camera() const override { return camera_; }
  std::string Describe() const override { return what_; }

 private:
  cv::VideoCapture cap_;
  std::string what_;
  bool camera_;
  double fps_ = 0;
  int64_t frame_count_ = -1, next_ = 0;
};

class FileListSource final : public FrameSource {
 public:
  FileListSource(std::vector<std::string> files, std::string root, double fps, std::string what,
                 std::vector<int64_t> sequences = {})
      : files_(std::move(files)), sequences_(std::move(sequences)), root_(std::move(root)), fps_(fps),
        what_(std::move(what)) {}
  bool Read(SourceFrame* f) override {
    while (next_ < files_.size()) {
      const size_t i = next_++;
      cv::Mat m = cv::imread((fs::path(root_) / files_[i]).string(), cv::IMREAD_COLOR);
      if (m.empty()) {
        ++unreadable_;
        continue;
      }
      f->bgr = m;
      f->index = static_cast<int64_t>(i);
      f->time_s = fps_ > 0 ? i / fps_ : 0.0;
      f->name = files_[i];
      f->sequence = i < sequences_.size() ? sequences_[i] : 0;
      return true;
    }
    return false;
  }
  double fps() const override { return fps_; }
  int64_t frame_count() const override { return static_cast<int64_t>(files_.size()); }
  std::string Describe() const override { return what_; }

 private:
  std::vector<std::string> files_;
  std::vector<int64_t> sequences_;  // per file (datasets); empty: all 0
  std::string root_;
  double fps_;
  std::string what_;
  size_t next_ = 0;
};

class MemorySource final : public FrameSource {
 public:
  MemorySource(std::vector<cv::Mat> frames, double fps, int loops)
      : frames_(std::move(frames)), fps_(fps), loops_(std::max(1, loops)) {}
  bool Read(SourceFrame* f) override {
    if (frames_.empty() || next_ >= static_cast<int64_t>(frames_.size()) * loops_) return false;
    f->bgr = frames_[next_ % frames_.size()];
    f->index = next_;
    f->time_s = fps_ > 0 ? next_ / fps_ : 0.0;
    f->name.clear();
    ++next_;
    return true;
  }
  double fps() const override { return fps_; }
  std::string Describe() const override {
    return std::to_string(frames_.size()) + " frames in memory x" + std::to_string(loops_);
  }

 private:
  std::vector<cv::Mat> frames_;
  double fps_;
  int loops_;
  int64_t next_ = 0;
};

bool AllDigits(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); });
}

}  // namespace

std::unique_ptr<FrameSource> CameraFrameSource(cv::VideoCapture capture, const std::string& what) {
  if (!capture.isOpened()) throw InputError(what + ": the capture is not open");
  return std::make_unique<VideoSource>(std::move(capture), what, true);
}

std::unique_ptr<FrameSource> OpenFrameSource(const std::string& spec, int dataset_camera) {
  if (spec.empty()) throw InputError("--input: empty");
  if (AllDigits(spec) || spec.rfind("/dev/video", 0) == 0) {
    cv::VideoCapture cap;
    if (AllDigits(spec)) cap.open(std::stoi(spec), cv::CAP_V4L2);
    else cap.open(spec, cv::CAP_V4L2);
    if (!cap.isOpened())
      throw InputError("--input " + spec + ": cannot open the camera (V4L2); check that it exists (ls /dev/video*) "
                       "and that no other program holds it");
    return CameraFrameSource(std::move(cap), "camera " + spec);
  }
  if (!fs::exists(spec)) throw InputError("--input '" + spec + "': no such file or folder");
  if (fs::is_directory(spec)) {
    std::vector<std::string> files;
    double fps = 30.0;
    if (fs::exists(fs::path(spec) / "manifest.json")) {
      const Dataset ds = Dataset::Open(spec);
      if (dataset_camera < 0 || dataset_camera >= static_cast<int>(ds.cameras().size()))
        throw InputError("dataset '" + spec + "' has no scope " + std::to_string(dataset_camera));
      std::vector<int64_t> sequences;
      for (const auto& r : ds.rows())
        if (r.camera == dataset_camera) files.push_back(r.image), sequences.push_back(r.sequence);
      if (ds.manifest().contains("options") && ds.manifest()["options"].contains("fps"))
        fps = ds.manifest()["options"]["fps"].get<double>();
      return std::make_unique<FileListSource>(files, spec, fps,
                                              "dataset " + spec + " scope " + std::to_string(dataset_camera),
                                              std::move(sequences));
    }
    for (const auto& e : fs::directory_iterator(spec)) {
      std::string ext = e.path().extension().string();
      std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
      if (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp" || ext == ".tif" || ext == ".tiff")
        files.push_back(e.path().filename().string());
    }
    std::sort(files.begin(), files.end());
    if (files.empty()) throw InputError("--input '" + spec + "': folder has no images (.png/.jpg/.bmp/.tif)");
    return std::make_unique<FileListSource>(files, spec, fps, "image folder " + spec);
  }
  cv::VideoCapture cap(spec, cv::CAP_FFMPEG);
  if (!cap.isOpened()) cap.open(spec);
  if (!cap.isOpened())
    throw InputError("--input '" + spec + "': not a video OpenCV/FFmpeg can read (corrupt, or an unknown format)");
  return std::make_unique<VideoSource>(std::move(cap), "video " + spec, false);
}

std::unique_ptr<FrameSource> MemoryFrameSource(std::vector<cv::Mat> frames, double fps, int loops) {
  return std::make_unique<MemorySource>(std::move(frames), fps, loops);
}

}  // namespace lapose
