// Module 1 of the reference paper (Sec. III-B1): the five ordered shaft points
// (point 1 = the tip, conventions.md) and, for the contour module's
// segmentation variant, a shaft mask.
//
// Two network formats run through OpenCV DNN (cv::dnn::readNetFromONNX):
//  * lapose heatmap models (train/train_detector.py; the shipped one is
//    models/lapose-detector.onnx): five point heatmaps and two mask logits at
//    half the input resolution; a point is the arg-max cell refined by a
//    soft-argmax over the 5×5 logits around it. Input size, stride, class
//    order and point spacing come from the model's ONNX metadata.
//  * YOLO-style five-class box detectors (the paper's formulation, for users
//    who trained one on their own rig): the point is the centre of the best
//    box of each class. Output contract in docs/detector.md.
//
// Point 1 is then refined by a second, small network (train/lapose_refiner.py;
// the shipped one is models/lapose-refiner.onnx) that looks at a 64×64 crop
// around it at twice the detector's resolution: the detector's heatmap cell is
// 10 px of a 1080p frame, too coarse for the tip (docs/detector.md).
//
// Not thread-safe (cv::dnn::Net keeps state); one detector per thread.
#pragma once

#include <array>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>
#include <string>
#include <vector>

#include "lapose/camera/working_resolution.h"

namespace lapose {

struct ShaftPoint {
  cv::Point2d px;           // distorted image pixels (OpenCV convention)
  double confidence = 0.0;  // 0..1; 0 when absent
  bool present = false;
};

// The learned shaft mask at the network's resolution, looked up at frame
// pixels: logit > 0 (p > 0.5) after bilinear interpolation of the cells,
// the value the frame-size mask holds at that pixel, without upsampling the
// whole frame (2–6 ms at 1080p; the width bound reads a few thousand pixels).
struct ShaftMaskLogits {
  cv::Mat logits;             // CV_32F, the cells of the letterboxed frame content
  double cells_per_px = 0.0;  // cell = (px + 0.5) · cells_per_px − 0.5
  bool empty() const { return logits.empty(); }
  bool On(int x, int y) const;
  // The mask as a frame-size CV_8U image (255 where the bilinear logit > 0,
  // as On), computed only inside `roi` (0 elsewhere): what the segmentation
  // contour reads, at the cost of the shaft's neighbourhood only.
  cv::Mat FrameMask(cv::Size frame, const cv::Rect& roi) const;
};

// A shaft mask for the geometry: the frame-size mask when there is one,
// else the network's logits looked up per pixel.
struct ShaftMaskView {
  ShaftMaskView() = default;
  ShaftMaskView(const cv::Mat& frame_mask) : frame(frame_mask) {}  // NOLINT: implicit on purpose
  ShaftMaskView(const cv::Mat& frame_mask, const ShaftMaskLogits& l) : frame(frame_mask), logits(l) {}
  cv::Mat frame;           // CV_8U, frame size, non-zero on the shaft (may be empty)
  ShaftMaskLogits logits;  // used when `frame` is empty
  bool empty() const { return frame.empty() && logits.empty(); }
  bool On(int x, int y) const {
    if (!frame.empty()) return x >= 0 && y >= 0 && x < frame.cols && y < frame.rows && frame.at<uint8_t>(y, x) != 0;
    return logits.On(x, y);
  }
};

struct PixelDetection {
  std::array<ShaftPoint, 5> points;
  // Frame-size CV_8U, 255 on the shaft; empty when the model has no mask
  // head or none was asked for. Only the region around the shaft is
  // upsampled (the rest is 0), which is what keeps it cheap at 1080p.
  cv::Mat shaft_mask;
  // The same mask as the network's logits (heatmap models with a mask
  // head; always filled, a 160×96 copy): what the width bound reads.
  ShaftMaskLogits mask_logits;
  // Tips of further instruments in view (heatmap models: other peaks of the
  // tip heatmap above the threshold, at least min_instrument_separation_px
  // from the tracked tip, on the network's shaft/head mask and at least
  // min_instrument_offset_px from the tracked shaft's line), most confident
  // first. `points` follow the most confident tip (see HeatmapDetector).
  std::vector<ShaftPoint> other_tips;
  int NumInstruments() const { return NumPresent() > 0 ? 1 + static_cast<int>(other_tips.size()) : 0; }
  int NumPresent() const;
  // The present points in order, and their numbers (0-4) among the five.
  // Stops at the first gap after point 1 is missing (a point list must
  // start at the tip to be usable by the edge search).
  void PresentPoints(std::vector<cv::Point2d>* points, std::vector<int>* index) const;
  // Re-expresses this detection, made on a frame of w's input size, in w's
  // working pixels (points, other tips, mask and logits' cell mapping), for
  // geometry stages that run on the upscaled frame.
  void ToWorking(const WorkingResolution& w);
};

struct DetectorOptions {
  // Path of an .onnx file, or "model" for the shipped models/lapose-detector.onnx
  // (looked up next to the executable's source tree; see ResolveModelPath).
  std::string model = "model";
  // The point-1 refiner: "model" (the shipped models/lapose-refiner.onnx),
  // "none", or a path of a refiner .onnx (train/train_refiner.py). It refines
  // point 1 of either model format.
  std::string refiner = "model";
  // The refiner looks at this many views of its crop (1, 2, 4 or 8: the crop,
  // flipped left-right, then up-down, then transposed; ApplyRefinerView) in
  // one batch and averages the points found. Each view costs one more run of
  // the refiner (1.3-1.6 ms here); measurements in models/README.md.
  int refiner_views = 1;
  // Heatmap models: the network looks at this many views of the letterboxed
  // frame in one batch (1, 2 or 4: as is, then flipped up-down, then
  // left-right and both), and the tip heatmap and the mask logits, each
  // view's flipped back, are averaged before decoding (points 2-5 stay the
  // frame's own). The network was trained with both flips, so each view is
  // a frame of its training distribution, and a gross miss in one view is
  // rarely the other's peak. Each view costs one more network run (module 1
  // 7.6 -> 12.6 ms with two, 22 ms with four, here; two keep live tracking
  // at 30 fps on two cores). 1, the default, keeps the inference within its
  // 8 ms budget, and recheck_jump_fraction below gives most of two views'
  // gain on the frames that need it (docs/detector.md, models/README.md
  // "Detector views", "Jump recheck").
  int detector_views = 1;
  // Heatmap models with one view: when point 1 lands farther than this
  // fraction of the frame's width from the last frame's point 1, the frame
  // is looked at again as two views would (the up-down view added; one
  // network run more, on that frame only). A tip does not move 5 % of the
  // frame between frames (the test sets' fastest: 93 px of 1920 at 10 fps),
  // but the network's gross misses on other instruments do (320-375 px, one
  // or two frames long). 0: off. The detector then depends on the frame
  // before, so a live run that drops frames can differ from an offline one
  // on such frames.
  double recheck_jump_fraction = 0.05;
  // "auto" (lapose metadata present → heatmap, else yolo), "heatmap", "yolo".
  std::string format = "auto";
  // Minimum confidence of a point (heatmap peak probability / YOLO score);
  // <= 0 takes the model's own default from its metadata (0.3 if none).
  double confidence_threshold = 0.0;
  // OpenCV's thread count (process-wide, set when the detector is made);
  // 0 leaves OpenCV's default.
  int threads = 0;
  // The frame-size shaft_mask (the segmentation contour needs it; the width
  // bound reads mask_logits, which is always there).
  bool compute_mask = true;
  // Heatmap models: run the network at this input size instead of the one in
  // its metadata (px, multiples of 16; 0 = the model's). The network is fully
  // convolutional and was trained over a 0.5–1.5× range of scales, so a
  // smaller input trades the points' precision (point 1 then rests on the
  // refiner) for speed (docs/detector.md has the measurements).
  int input_width = 0;
  int input_height = 0;
  // Two tip peaks closer than this (frame px) are one instrument.
  double min_instrument_separation_px = 150.0;
  // A further tip this close to the tracked shaft's line is the same instrument (px).
  double min_instrument_offset_px = 60.0;
  // At most this many instruments are looked for (1: no search for others,
  // and every point the arg-max of its heatmap, as trained).
  int max_instruments = 2;
  // Point 1 beyond the head: when another peak of the tip heatmap, within
  // this many logits of the best, lies on the shaft between the best peak
  // and the far points (5 % to 60 % of the way, near the line), that peak is
  // point 1. The dark end of long closed jaws (or their shadow) can look
  // like a shaft's end; the true junction is then the runner-up (seeds
  // 9021 / 9031 of the unseen-scope set: 177-218 px misses; measured on
  // 2,880 frames, docs/detector.md). 0: off. Needs max_instruments > 1.
  double tip_runner_up_margin_logit = 0.3;
  // Which end is the tip: points 2-5 are reflected through point 1 when the
  // frame just beside point 1 on their side is brighter than on the other
  // side by more than this (grey levels 0-255, medians over 0.1-0.5 of one
  // point spacing along the points' line). Point 1 is where the dark shaft
  // meets the metallic head (conventions.md), so the shaft side is the dark
  // one; a network trained on one synthetic instrument puts points 2-5 on
  // long real jaws (measured on real in-vivo frames: docs/detector.md).
  // 0: off (parity checks compare the networks alone).
  double orient_min_contrast = 25.0;
  // Heatmap models with an offset output (train/train_offsets.py): points
  // 2-5 placed at point 1 plus the offsets the network reads there, instead
  // of at their own heatmaps' peaks (which have nothing local to peak on
  // along a uniform shaft and land tens of px short). Whether a point is
  // present still comes from its heatmap. false: the heatmaps' peaks.
  bool use_offsets = true;
  // YOLO models carry no metadata: their input size and point spacing.
  int yolo_input_width = 640;
  int yolo_input_height = 640;
  double yolo_point_spacing_mm = 10.0;
  void Check() const;
};

class PixelDetector {
 public:
  virtual ~PixelDetector() = default;
  virtual PixelDetection Detect(const cv::Mat& bgr) = 0;
  // Axial spacing of the five points (mm) that the model was trained with.
  virtual double point_spacing_mm() const = 0;
  virtual std::string Describe() const = 0;
  // Whether Detect fills mask_logits (the lapose heatmap models' shaft
  // mask), which the segmentation contour needs.
  virtual bool has_shaft_mask() const { return false; }
  // Frames looked at again by the jump recheck so far
  // (DetectorOptions::recheck_jump_fraction).
  virtual int rechecked_frames() const { return 0; }
  // A new stream of frames begins (another video, or the same one again):
  // forgets the frames seen so far, what the jump recheck compares with and
  // its count (rechecked_frames() is 0 after it).
  virtual void ResetStream() {}
};

// Loads a model; throws InputError naming the file and what is wrong.
std::unique_ptr<PixelDetector> MakePixelDetector(const DetectorOptions& options);

// "model" → the shipped file `shipped_name` (in $LAPOSE_MODEL_DIR, else the
// LAPOSE_MODEL_DIR of the build); anything else is returned as is.
std::string ResolveModelPath(const std::string& model, const std::string& shipped_name = "lapose-detector.onnx");

// The key/value metadata of an ONNX file (ModelProto.metadata_props).
// OpenCV's importer does not expose it, and the ONNX protobuf schema is not
// needed to read one top-level repeated field, so this walks the wire format.
std::map<std::string, std::string> ReadOnnxMetadata(const std::string& path);

// meta[key], or an InputError "<what> '<path>': metadata has no '<key>'
// (re-export it with <trainer>)". Shared by every lapose ONNX model.
std::string NeedOnnxMetadata(const std::map<std::string, std::string>& meta, const std::string& key,
                             const std::string& path, const std::string& what, const std::string& trainer);

// An ONNX file through OpenCV DNN on the CPU; an InputError naming `what`
// and the file when OpenCV cannot load it.
cv::dnn::Net LoadOnnxNet(const std::string& path, const std::string& what);

// Runs `net` twice on `blob` (every output), as each model does at load:
// OpenCV DNN allocates its buffers on the first passes (the first frame took
// ~100 ms more, and a live run dropped the frames that arrived meanwhile).
// Returns the last pass's outputs.
std::vector<cv::Mat> WarmUpOnnxNet(cv::dnn::Net& net, const cv::Mat& blob);

// DetectorOptions::tip_runner_up_margin_logit, exposed for tests: the index
// in `tip_peaks` (most confident first, frame px) of the peak to take as
// point 1, given the far end of the shaft `far_px`: 0 unless a runner-up
// within `margin_logit` of the best lies on the shaft between them.
size_t TipPeakOnTheShaft(const std::vector<ShaftPoint>& tip_peaks, const cv::Point2d& far_px, double margin_logit);

// The offset output [1, 8, h, w] (train/train_offsets.py) read bilinearly
// at point 1's network-input position p1_in: points 2-5 relative to point
// 1, in network-input px. `stride`, `unit_px`: the model's offset_stride
// and offset_unit_px metadata.
std::array<cv::Point2d, 4> ReadOffsets(const cv::Mat& offsets, const cv::Point2d& p1_in, int stride, double unit_px);
// Heatmap decoding, exposed for tests: `heat` is one CV_32F logit map; the
// result is in map cells (sub-cell), confidence = sigmoid(peak logit).
ShaftPoint DecodeHeatmap(const cv::Mat& heat, int softargmax_radius, double threshold);
// Up to max_peaks peaks above threshold, most confident first, each at least
// min_separation_cells from those before it (greedy: the arg-max, then the
// arg-max outside the discs already taken, ...), each decoded as above.
std::vector<ShaftPoint> DecodeHeatmapPeaks(const cv::Mat& heat, int softargmax_radius, double threshold,
                                           double min_separation_cells, int max_peaks);
// The orientation rule of DetectorOptions::orient_min_contrast applied to
// `det` (points 2-5 reflected through point 1; reflected points that leave
// the frame become absent). True when it reflected them. Points on both
// sides of point 1 are made one-sided either way: unreflected, those behind
// point 1 (away from the farthest point) become absent; reflected, those
// already behind it stay.
bool OrientPointsByShading(const cv::Mat& bgr, double min_contrast, PixelDetection* det);
// Soft-argmax over a whole CV_32F logit map (the refiner's decoding): the
// expected (x, y) in map cells under softmax(logits).
cv::Point2d SoftArgmax(const cv::Mat& logits);
// The refiner's views (DetectorOptions::refiner_views): view i of a square
// crop is, in this order, transposed (i >= 4), flipped left-right (i odd)
// and flipped up-down (i = 2, 3, 6, 7), as train/lapose_refiner.py's view().
// UndoRefinerView maps a point found in view i of a crop of side `crop` px
// back to the crop's own pixel coordinates.
void ApplyRefinerView(const cv::Mat& crop, int view, cv::Mat* out);
cv::Point2d UndoRefinerView(cv::Point2d p, int view, int crop);

}  // namespace lapose
