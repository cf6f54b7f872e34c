#include "lapose/pixel_detection/pixel_detection.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "lapose/pixel_detection/area_resize.h"
#include "lapose/pixel_detection/fast_layers.h"
#include "lapose/util/error.h"

namespace lapose {
namespace fs = std::filesystem;

bool ShaftMaskLogits::On(int x, int y) const {
  if (logits.empty() || x < 0 || y < 0) return false;
  // Bilinear with the border replicated, as UpsampleMask's warp.
  const double cx = std::clamp((x + 0.5) * cells_per_px - 0.5, 0.0, logits.cols - 1.0);
  const double cy = std::clamp((y + 0.5) * cells_per_px - 0.5, 0.0, logits.rows - 1.0);
  const int x0 = static_cast<int>(cx), y0 = static_cast<int>(cy);
  const int x1 = std::min(x0 + 1, logits.cols - 1), y1 = std::min(y0 + 1, logits.rows - 1);
  const double fx = cx - x0, fy = cy - y0;
  const float* r0 = logits.ptr<float>(y0);
  const float* r1 = logits.ptr<float>(y1);
  const double v = (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x1]);
  return v > 0;
}

cv::Mat ShaftMaskLogits::FrameMask(cv::Size frame, const cv::Rect& roi_in) const {
  cv::Mat out = cv::Mat::zeros(frame, CV_8U);
  const cv::Rect roi = roi_in & cv::Rect(0, 0, frame.width, frame.height);
  if (logits.empty() || roi.empty()) return out;
  // Inverse map frame pixel (u, v) -> cell (u + 0.5)·c - 0.5, c = cells_per_px.
  const double c = cells_per_px;
  cv::Mat m = (cv::Mat_<double>(2, 3) << c, 0, (roi.x + 0.5) * c - 0.5, 0, c, (roi.y + 0.5) * c - 0.5);
  cv::Mat up;
  cv::warpAffine(logits, up, m, roi.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_REPLICATE);
  cv::Mat dst = out(roi);
  cv::compare(up, 0.0f, dst, cv::CMP_GT);  // 255 where p > 0.5, in one pass (no temporary mask)
  return out;
}

int PixelDetection::NumPresent() const {
  int n = 0;
  for (const auto& p : points) n += p.present;
  return n;
}

void PixelDetection::PresentPoints(std::vector<cv::Point2d>* pts, std::vector<int>* index) const {
  pts->clear();
  index->clear();
  if (!points[0].present) return;  // no tip, no usable ordering
  for (int k = 0; k < 5; ++k) {
    if (!points[k].present) continue;
    pts->push_back(points[k].px);
    index->push_back(k);
  }
}

void PixelDetection::ToWorking(const WorkingResolution& w) {
  if (!w.scaled()) return;
  for (ShaftPoint& p : points)
    if (p.present) p.px = w.ToWorking(p.px);
  for (ShaftPoint& p : other_tips) p.px = w.ToWorking(p.px);
  // cell = (px + 0.5) c − 0.5 with px + 0.5 = (working px + 0.5) / s: the
  // same form with c / s (the working size keeps the aspect, so one s).
  if (!mask_logits.empty()) mask_logits.cells_per_px /= w.scale_x();
  if (!shaft_mask.empty()) shaft_mask = w.Frame(shaft_mask, true);
}

void DetectorOptions::Check() const {
  if (model.empty()) throw InputError("--detector: empty model path");
  if (refiner.empty()) throw InputError("--refiner: empty (give model, none or PATH.onnx)");
  if (refiner_views != 1 && refiner_views != 2 && refiner_views != 4 && refiner_views != 8)
    throw InputError("--refiner-views " + std::to_string(refiner_views) + ": use 1, 2, 4 or 8");
  if (detector_views != 1 && detector_views != 2 && detector_views != 4)
    throw InputError("--detector-views " + std::to_string(detector_views) + ": use 1, 2 or 4");
  if (!(recheck_jump_fraction >= 0 && recheck_jump_fraction <= 1))
    throw InputError("--detector-recheck-jump must be in [0, 1] (a fraction of the frame's width; 0: off)");
  if (format != "auto" && format != "heatmap" && format != "yolo")
    throw InputError("--detector-format '" + format + "': use auto, heatmap or yolo");
  if (!(confidence_threshold < 1.0)) throw InputError("--confidence-threshold must be < 1");
  if (threads < 0) throw InputError("--detector-threads must be >= 0");
  if (yolo_input_width < 32 || yolo_input_height < 32 || yolo_input_width % 32 || yolo_input_height % 32)
    throw InputError("--yolo-input must be multiples of 32 px, at least 32");
  if (input_width < 0 || input_height < 0 || input_width % 16 || input_height % 16 ||
      (input_width == 0) != (input_height == 0))
    throw InputError("--detector-input: both sides multiples of 16 px (or 0x0 for the model's own size)");
  if (!(yolo_point_spacing_mm > 0)) throw InputError("--yolo-point-spacing-mm must be > 0");
  if (!(min_instrument_separation_px > 0)) throw InputError("detector.min_instrument_separation_px must be > 0");
  if (max_instruments < 1) throw InputError("detector.max_instruments must be >= 1");
  if (!(tip_runner_up_margin_logit >= 0))
    throw InputError("detector.tip_runner_up_margin_logit must be >= 0 (logits; 0: off)");
  if (!(min_instrument_offset_px > 0)) throw InputError("detector.min_instrument_offset_px must be > 0");
  if (!(orient_min_contrast >= 0 && orient_min_contrast <= 255))
    throw InputError("--orient-min-contrast must be in [0, 255] (grey levels; 0: off)");
}

std::string ResolveModelPath(const std::string& model, const std::string& shipped_name) {
  if (model != "model") return model;
  if (const char* env = std::getenv("LAPOSE_MODEL_DIR")) return (fs::path(env) / shipped_name).string();
#ifdef LAPOSE_MODEL_DIR
  return (fs::path(LAPOSE_MODEL_DIR) / shipped_name).string();
#else
  return (fs::path("models") / shipped_name).string();
#endif
}

namespace {

// Protobuf wire format: just enough to walk top-level fields.
bool ReadVarint(const std::string& b, size_t* pos, uint64_t* v) {
  *v = 0;
  for (int shift = 0; shift < 64; shift += 7) {
    if (*pos >= b.size()) return false;
    const uint8_t c = static_cast<uint8_t>(b[(*pos)++]);
    *v |= static_cast<uint64_t>(c & 0x7f) << shift;
    if (!(c & 0x80)) return true;
  }
  return false;
}

// Calls on_field(field, wire_type, payload) for length-delimited fields and
// skips the others; false on malformed input.
template <typename F>
bool WalkFields(const std::string& b, F on_field) {
  size_t pos = 0;
  while (pos < b.size()) {
    uint64_t key = 0, v = 0;
    if (!ReadVarint(b, &pos, &key)) return false;
    const int field = static_cast<int>(key >> 3), wire = static_cast<int>(key & 7);
    switch (wire) {
      case 0:
        if (!ReadVarint(b, &pos, &v)) return false;
        break;
      case 1:
        pos += 8;
        break;
      case 5:
        pos += 4;
        break;
      case 2:
        if (!ReadVarint(b, &pos, &v) || v > b.size() - pos) return false;
        on_field(field, b.substr(pos, v));
        pos += v;
        break;
      default:
        return false;
    }
    if (pos > b.size()) return false;
  }
  return true;
}

double Sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }

std::string Need(const std::map<std::string, std::string>& meta, const std::string& key, const std::string& path) {
  return NeedOnnxMetadata(meta, key, path, "model", "train/train_detector.py");
}

// `path` exists (MakePixelDetector checked it).
cv::dnn::Net LoadNet(const std::string& path) { return LoadOnnxNet(path, "model"); }

class HeatmapDetector final : public PixelDetector {
 public:
  HeatmapDetector(const DetectorOptions& o, const std::string& path, const std::map<std::string, std::string>& meta)
      : o_(o), path_(path) {
    const std::string format = Need(meta, "lapose_format", path);
    if (format == "lapose-refiner-v1")
      throw InputError("model '" + path + "' is a point-1 refiner, not a detector: give it as --refiner");
    if (format != "lapose-heatmap-v1")
      throw InputError("model '" + path + "': unknown lapose_format '" + format + "'");
    in_w_ = o.input_width > 0 ? o.input_width : std::stoi(Need(meta, "input_width", path));
    in_h_ = o.input_height > 0 ? o.input_height : std::stoi(Need(meta, "input_height", path));
    stride_ = std::stoi(Need(meta, "stride", path));
    spacing_mm_ = std::stod(Need(meta, "point_spacing_mm", path));
    radius_ = meta.count("softargmax_radius") ? std::stoi(meta.at("softargmax_radius")) : 2;
    const std::string classes = Need(meta, "classes", path);
    if (classes != "p1,p2,p3,p4,p5")
      throw InputError("model '" + path + "': classes '" + classes + "', expected p1,p2,p3,p4,p5 (tip first)");
    threshold_ = o.confidence_threshold > 0          ? o.confidence_threshold
                 : meta.count("confidence_threshold") ? std::stod(meta.at("confidence_threshold"))
                                                      : 0.3;
    net_ = LoadNet(path);
    canvas_ = cv::Mat::zeros(in_h_, in_w_, CV_8UC3);
    // Views 2.. get buffers of their own: a flip into a header that shares
    // the canvas's pixels would flip the canvas in place.
    // (Two at least: the jump recheck's up-down view.)
    views_.assign(1, canvas_);
    for (int i = 1; i < std::max(2, o.detector_views); ++i) views_.push_back(canvas_.clone());
    cv::dnn::blobFromImages(std::vector<cv::Mat>(views_.begin(), views_.begin() + o.detector_views), blob_, 1.0 / 255.0,
                            cv::Size(), cv::Scalar(), false, false);
    const std::vector<cv::Mat> outs = WarmUpOnnxNet(net_, blob_);
    has_mask_ = std::any_of(outs.begin(), outs.end(), [](const cv::Mat& m) { return m.dims == 4 && m.size[1] == 2; });
    has_offsets_ = std::any_of(outs.begin(), outs.end(), [](const cv::Mat& m) { return m.dims == 4 && m.size[1] == 8; });
    if (has_offsets_) {
      offset_unit_px_ = std::stod(Need(meta, "offset_unit_px", path));
      offset_stride_ = std::stoi(Need(meta, "offset_stride", path));
    }
  }
  bool has_shaft_mask() const override { return has_mask_; }

  double point_spacing_mm() const override { return spacing_mm_; }
  std::string Describe() const override {
    std::ostringstream s;
    s << "lapose heatmap model " << path_ << " (" << in_w_ << "x" << in_h_ << ", stride " << stride_ << ", threshold "
      << threshold_;
    if (o_.detector_views > 1) s << ", " << o_.detector_views << " views";
    if (o_.detector_views == 1 && o_.recheck_jump_fraction > 0)
      s << ", jumps over " << 100 * o_.recheck_jump_fraction << " % of the width rechecked";
    s << ")";
    return s.str();
  }

  PixelDetection Detect(const cv::Mat& bgr) override {
    if (bgr.empty() || bgr.type() != CV_8UC3) throw std::invalid_argument("Detect: expected a non-empty CV_8UC3 frame");
    const double s = std::min(static_cast<double>(in_w_) / bgr.cols, static_cast<double>(in_h_) / bgr.rows);
    const int nw = std::clamp(static_cast<int>(std::lround(bgr.cols * s)), 1, in_w_);
    const int nh = std::clamp(static_cast<int>(std::lround(bgr.rows * s)), 1, in_h_);
    canvas_.setTo(cv::Scalar::all(0));
    // Area averaging in two steps when shrinking 4× or more: OpenCV's 2×
    // area path is vectorised, and 1080p → 320×180 as 2× then 3× takes about
    // half the time of one 6× step (measured 1.3 vs 2.4 ms here), within one
    // grey level of it. train/lapose_detector.py letterbox() does the same.
    const cv::Mat* src = &bgr;
    if (bgr.cols >= 4 * nw && bgr.rows >= 4 * nh) {
      cv::resize(bgr, half_, cv::Size(bgr.cols / 2, bgr.rows / 2), 0, 0, cv::INTER_AREA);
      src = &half_;
    }
    cv::Mat content = canvas_(cv::Rect(0, 0, nw, nh));
    ResizeArea(*src, content);  // cv::resize INTER_AREA, byte for byte (faster at 3x: 1080p)
    const int n_views = o_.detector_views;
    views_[0] = canvas_;
    for (int i = 1; i < n_views; ++i) cv::flip(canvas_, views_[i], FlipCode(i));
    std::vector<cv::Mat> outs = Forward(std::vector<cv::Mat>(views_.begin(), views_.begin() + n_views));
    // Views (DetectorOptions::detector_views): the tip heatmap and the mask
    // averaged over them; points 2-5 and any offsets from the frame as is.
    if (n_views > 1)
      for (cv::Mat& m : outs) m = AverageViews(SplitViews(m, n_views));
    PixelDetection det = Decode(outs, bgr, s, nw, nh);
    // The jump recheck (DetectorOptions::recheck_jump_fraction): one view's
    // point 1 far from the last frame's is looked at again with the
    // up-down view, as two views would have seen it.
    const bool jumped = n_views == 1 && o_.recheck_jump_fraction > 0 && has_last_tip_ && det.points[0].present &&
                        cv::norm(det.points[0].px - last_tip_px_) > o_.recheck_jump_fraction * bgr.cols;
    if (jumped) {
      // The first pass's outputs live in the network's buffers, which the
      // second pass reuses: copied before it runs.
      for (cv::Mat& m : outs) m = m.clone();
      cv::flip(canvas_, views_[1], FlipCode(1));
      const std::vector<cv::Mat> second = Forward({views_[1]});
      for (size_t i = 0; i < outs.size(); ++i) outs[i] = AverageViews({outs[i], second[i]});
      det = Decode(outs, bgr, s, nw, nh);
      ++rechecks_;
    }
    has_last_tip_ = det.points[0].present;
    if (has_last_tip_) last_tip_px_ = det.points[0].px;
    return det;
  }

  int rechecked_frames() const override { return rechecks_; }
  void ResetStream() override {
    has_last_tip_ = false;
    rechecks_ = 0;
  }

 private:
  std::vector<cv::Mat> Forward(const std::vector<cv::Mat>& images) {
    cv::dnn::blobFromImages(images, blob_, 1.0 / 255.0, cv::Size(), cv::Scalar(), /*swapRB=*/false, /*crop=*/false);
    net_.setInput(blob_);
    std::vector<cv::Mat> outs;
    net_.forward(outs, net_.getUnconnectedOutLayersNames());
    return outs;
  }

  // The network's outputs (one view's, or views averaged) decoded for a
  // frame letterboxed at scale s into nw × nh.
  PixelDetection Decode(const std::vector<cv::Mat>& outs, const cv::Mat& bgr, double s, int nw, int nh) const {
    const cv::Mat* heat = nullptr;
    const cv::Mat* mask = nullptr;
    const cv::Mat* offsets = nullptr;
    for (const auto& m : outs) {
      if (m.dims != 4) continue;
      if (m.size[1] == 5) heat = &m;
      if (m.size[1] == 2) mask = &m;
      if (m.size[1] == 8) offsets = &m;
    }
    if (!heat) throw std::runtime_error("model '" + path_ + "' gave no [1,5,H,W] heatmap output");
    const int oh = heat->size[2], ow = heat->size[3];
    PixelDetection det;
    // Heatmap cells → frame pixels; a peak in the letterbox padding is not a
    // point of this frame.
    auto to_frame = [&](ShaftPoint p) {
      const double u_in = (p.px.x + 0.5) * stride_ - 0.5, v_in = (p.px.y + 0.5) * stride_ - 0.5;
      p.px = {(u_in + 0.5) / s - 0.5, (v_in + 0.5) / s - 0.5};
      p.present = p.px.x >= -0.5 && p.px.y >= -0.5 && p.px.x <= bgr.cols - 0.5 && p.px.y <= bgr.rows - 0.5;
      return p;
    };
    // Heatmap k's peaks at least separation_px apart, in frame px (may hold
    // peaks outside the frame: present = false).
    auto peaks = [&](int k, double separation_px, int max_peaks) {
      cv::Mat map(oh, ow, CV_32F, const_cast<float*>(heat->ptr<float>(0, k)));
      std::vector<ShaftPoint> found = DecodeHeatmapPeaks(map, radius_, threshold_, separation_px * s / stride_, max_peaks);
      for (ShaftPoint& p : found) p = to_frame(p);
      return found;
    };
    std::array<std::vector<ShaftPoint>, 5> cand;
    // One more candidate than instruments: a heatmap can also peak twice
    // along one shaft (points 2-5 are ambiguous along the axis).
    for (int k = 0; k < 5; ++k)
      cand[k] = peaks(k, o_.min_instrument_separation_px, o_.max_instruments > 1 ? o_.max_instruments + 1 : 1);
    if (o_.tip_runner_up_margin_logit > 0 && o_.max_instruments > 1 && !cand[0].empty() && cand[0][0].present) {
      // Point 1 beyond the head (DetectorOptions::tip_runner_up_margin_logit):
      // the tip heatmap's peaks at least 40 px apart (the instruments'
      // separation would hide a runner-up on the same shaft), the far end
      // the arg-max of the farthest point's heatmap.
      const ShaftPoint* far = nullptr;
      for (int k = 4; k >= 1 && !far; --k)
        if (!cand[k].empty() && cand[k][0].present) far = &cand[k][0];
      if (far) {
        const std::vector<ShaftPoint> near_peaks = peaks(0, 40.0, 4);
        const size_t j = TipPeakOnTheShaft(near_peaks, far->px, o_.tip_runner_up_margin_logit);
        if (j > 0) cand[0].insert(cand[0].begin(), near_peaks[j]);  // the old best stays a candidate, on this shaft's line
      }
    }
    // Each point: its heatmap's most confident peak that continues the
    // instrument of point 1 — for point 2 the peak nearest point 1, for
    // points 3-5 the most confident one near the line from point 1 through
    // the last point taken. With one
    // instrument in view this is the arg-max; with two, the points of the
    // other shaft (often the arg-max of a heatmap) are not mixed in.
    if (!cand[0].empty() && cand[0][0].present) det.points[0] = cand[0][0];
    for (int k = 1; k < 5 && o_.max_instruments == 1; ++k)
      if (!cand[k].empty() && cand[k][0].present) det.points[k] = cand[k][0];  // arg-max, as trained
    for (int k = 1; k < 5 && o_.max_instruments > 1; ++k) {
      const ShaftPoint* prev = nullptr;
      for (int j = k - 1; j >= 1 && !prev; --j)
        if (det.points[j].present) prev = &det.points[j];
      const ShaftPoint* chosen = nullptr;
      for (const ShaftPoint& c : cand[k]) {
        if (!c.present) continue;
        if (!det.points[0].present) {
          chosen = &c;  // no tip: as trained
          break;
        }
        if (!prev) {
          if (!chosen || cv::norm(c.px - det.points[0].px) < cv::norm(chosen->px - det.points[0].px)) chosen = &c;
          continue;
        }
        // Off the line by at most 20 px + 5 % of the distance along it: the
        // line from point 1 through a point ~50 px away is a few degrees off.
        const cv::Point2d d = prev->px - det.points[0].px;
        const double len = cv::norm(d);
        const cv::Point2d rel = c.px - det.points[0].px;
        if (len < 1 || std::abs(rel.cross(d)) / len <= 20.0 + 0.05 * std::abs(rel.dot(d)) / len) {
          chosen = &c;
          break;
        }
      }
      if (chosen) det.points[k] = *chosen;
    }
    if (offsets && o_.use_offsets && det.points[0].present) {
      // Point 1 (frame px) → input px, where the offset map is read.
      const cv::Point2d p1_in((det.points[0].px.x + 0.5) * s - 0.5, (det.points[0].px.y + 0.5) * s - 0.5);
      const std::array<cv::Point2d, 4> rel = ReadOffsets(*offsets, p1_in, offset_stride_, offset_unit_px_);
      // Only the distance along the shaft is taken from the offsets; the
      // direction stays the heatmaps' (from point 1 along the sum of its
      // points' displacements). The heatmaps' points lie on the midline
      // across the shaft, to about a pixel, where the offsets are several
      // px off, and the edge search takes its direction from the points:
      // with the offsets' own directions the pose was 10x worse
      // (docs/detector.md, "Offset head"; figures in models/README.md).
      cv::Point2d dir(0, 0);
      for (int k = 1; k < 5; ++k)
        if (det.points[k].present) dir += det.points[k].px - det.points[0].px;
      const double dir_len = cv::norm(dir);
      const cv::Point2d unit_in = dir * (1.0 / std::max(dir_len, 1e-6));  // frame and input px share directions
      for (int k = 1; k < 5 && dir_len >= 1e-6; ++k) {
        if (!det.points[k].present) continue;  // presence stays the heatmap's
        const cv::Point2d q_in = p1_in + unit_in * rel[k - 1].dot(unit_in);
        det.points[k].px = {(q_in.x + 0.5) / s - 0.5, (q_in.y + 0.5) / s - 0.5};
        det.points[k].present = det.points[k].px.x >= -0.5 && det.points[k].px.y >= -0.5 &&
                                det.points[k].px.x <= bgr.cols - 0.5 && det.points[k].px.y <= bgr.rows - 0.5;
      }
    }
    // Further instruments: another tip peak counts only where the network's
    // mask says shaft or head, and away from the tracked shaft's line (on the
    // unseen-scope test set, single-instrument frames have secondary tip
    // peaks of up to 0.62 confidence, all on or near the tracked shaft).
    if (det.points[0].present && mask && cand[0].size() > 1) {
      cv::Point2d mean(0, 0);
      int n = 0;
      for (int k = 1; k < 5; ++k)
        if (det.points[k].present) mean += det.points[k].px, ++n;
      const cv::Point2d a = det.points[0].px;
      const cv::Point2d d = n ? mean * (1.0 / n) - a : cv::Point2d();
      const double len = cv::norm(d);
      auto on_mask = [&](const cv::Point2d& frame_px) {
        // Frame pixel → input pixel edge coordinate (px + 0.5)·s → its cell.
        const int x = static_cast<int>((frame_px.x + 0.5) * s / stride_);
        const int y = static_cast<int>((frame_px.y + 0.5) * s / stride_);
        if (x < 0 || y < 0 || x >= mask->size[3] || y >= mask->size[2]) return false;
        return mask->ptr<float>(0, 0)[y * mask->size[3] + x] > 0 || mask->ptr<float>(0, 1)[y * mask->size[3] + x] > 0;
      };
      for (size_t i = 1; i < cand[0].size(); ++i) {
        const ShaftPoint& q = cand[0][i];
        if (!q.present || len < 1 || !on_mask(q.px)) continue;
        if (cv::norm(q.px - a) < o_.min_instrument_separation_px) continue;  // the same tip
        if (std::abs((q.px - a).cross(d)) / len >= o_.min_instrument_offset_px) det.other_tips.push_back(q);
      }
    }
    if (mask) {
      // The shaft logits over the frame's content (not the letterbox padding).
      const int cw = std::min(mask->size[3], (nw + stride_ - 1) / stride_);
      const int ch = std::min(mask->size[2], (nh + stride_ - 1) / stride_);
      cv::Mat(mask->size[2], mask->size[3], CV_32F, const_cast<float*>(mask->ptr<float>(0, 0)))(cv::Rect(0, 0, cw, ch))
          .copyTo(det.mask_logits.logits);
      det.mask_logits.cells_per_px = s / stride_;
      if (o_.compute_mask) det.shaft_mask = UpsampleMask(det.mask_logits, s, bgr.size());
    }
    return det;
  }

  // Bilinear upsampling of the shaft logits, thresholded at 0 (p = 0.5),
  // only over the cells that might be shaft (logit > -2) plus a border.
  // `content`: the shaft logits over the frame's content (mask_logits).
  cv::Mat UpsampleMask(const ShaftMaskLogits& content, double s, cv::Size frame) const {
    std::vector<cv::Point> cells;
    cv::findNonZero(content.logits > -2.0f, cells);
    if (cells.empty()) return cv::Mat::zeros(frame, CV_8U);
    cv::Rect box = cv::boundingRect(cells);
    // Cell x covers frame pixels around ((x + 0.5)·stride)/s − 0.5.
    auto to_frame = [&](double cell) { return ((cell + 0.5) * stride_) / s - 0.5; };
    const double half = stride_ / s;
    const cv::Rect roi(cv::Point(static_cast<int>(std::floor(to_frame(box.x) - half)),
                                 static_cast<int>(std::floor(to_frame(box.y) - half))),
                       cv::Point(static_cast<int>(std::ceil(to_frame(box.x + box.width - 1) + half)) + 1,
                                 static_cast<int>(std::ceil(to_frame(box.y + box.height - 1) + half)) + 1));
    return content.FrameMask(frame, roi);
  }

  // cv::flip's code for detector view i (DetectorOptions::detector_views):
  // 1 up-down, 2 left-right, 3 both. Up-down first: as the second view it
  // fixes the gross tip misses on other instruments that left-right does
  // not (held-out instruments' point 1 2.8 against 5.7 px mean).
  static int FlipCode(int view) { return view == 1 ? 0 : view == 2 ? 1 : -1; }
  // A [views, C, H, W] output as the views' [1, C, H, W] slices (headers).
  static std::vector<cv::Mat> SplitViews(const cv::Mat& out, int n_views) {
    if (out.dims != 4 || out.size[0] != n_views) return {out};
    const int one[] = {1, out.size[1], out.size[2], out.size[3]};
    std::vector<cv::Mat> views;
    for (int v = 0; v < n_views; ++v) views.emplace_back(4, one, CV_32F, const_cast<float*>(out.ptr<float>(v)));
    return views;
  }
  // One output of the views (view v's [1, C, H, W], view v as FlipCode(v)
  // made it) as one view's: its first `averaged` channels the mean over the
  // views, each view's map flipped back first; the other channels view 0's
  // (the frame as is). A flip of the input is a flip of the output cells
  // exactly (cell i covers input px stride·i .. stride·i + stride − 1, and
  // the input's sides are multiples of the stride), so the maps line up
  // cell for cell.
  // Why only the tip heatmap and the mask: points 2-5 have nothing local to
  // peak on along a uniform shaft, the views disagree on where along it, and
  // their averaged maps peak elsewhere again, which moves the span the edge
  // search reads (all five averaged: held-out instruments' orientation
  // 0.25 → 0.45°; models/README.md, "Detector views"). Offsets are vectors,
  // which a flip would turn as well: view 0's.
  static cv::Mat AverageViews(const std::vector<cv::Mat>& views) {
    const cv::Mat& first = views[0];
    if (views.size() == 1 || first.dims != 4) return first;
    const int c = first.size[1], h = first.size[2], w = first.size[3];
    const int averaged = c == 5 ? 1 : c == 2 ? 2 : 0;  // heatmaps: the tip's; the mask: both; offsets: none
    cv::Mat mean = first.clone();
    cv::Mat flipped;
    for (int k = 0; k < averaged; ++k) {
      cv::Mat acc(h, w, CV_32F, mean.ptr<float>(0, k));
      for (size_t v = 1; v < views.size(); ++v) {
        cv::flip(cv::Mat(h, w, CV_32F, const_cast<float*>(views[v].ptr<float>(0, k))), flipped,
                 FlipCode(static_cast<int>(v)));
        acc += flipped;
      }
      acc *= 1.0 / static_cast<double>(views.size());
    }
    return mean;
  }

  DetectorOptions o_;
  std::string path_;
  int in_w_ = 0, in_h_ = 0, stride_ = 2, radius_ = 2;
  double spacing_mm_ = 10.0, threshold_ = 0.3;
  bool has_mask_ = false;
  bool has_offsets_ = false;
  double offset_unit_px_ = 64.0;
  int offset_stride_ = 16;
  cv::dnn::Net net_;
  cv::Mat canvas_, half_, blob_;
  std::vector<cv::Mat> views_;
  // The jump recheck's memory: point 1 of the last frame (frame px).
  bool has_last_tip_ = false;
  cv::Point2d last_tip_px_;
  int rechecks_ = 0;
};

// YOLO contract (docs/detector.md): input NCHW RGB/255, letterboxed at the
// centre with grey 114 (as YOLOv5/v7/v8 train); one output, either
// [1, N, 10] = (cx, cy, w, h, objectness, 5 class scores) or
// [1, 9, N] = (cx, cy, w, h, 5 class scores), in input pixels.
class YoloDetector final : public PixelDetector {
 public:
  YoloDetector(const DetectorOptions& o, const std::string& path) : o_(o), path_(path) {
    threshold_ = o.confidence_threshold > 0 ? o.confidence_threshold : 0.25;
    net_ = LoadNet(path);
    // A model exported for another input size fails here, named.
    const cv::Mat blank(o.yolo_input_height, o.yolo_input_width, CV_8UC3, cv::Scalar::all(114));
    try {
      WarmUpOnnxNet(net_, cv::dnn::blobFromImage(blank, 1.0 / 255.0, cv::Size(), cv::Scalar(), true, false));
    } catch (const cv::Exception& e) {
      throw InputError("YOLO model '" + path + "' does not run at --yolo-input " + std::to_string(o.yolo_input_width) +
                       " " + std::to_string(o.yolo_input_height) + " (give the size it was exported for): " + e.what());
    }
  }
  double point_spacing_mm() const override { return o_.yolo_point_spacing_mm; }
  std::string Describe() const override {
    std::ostringstream s;
    s << "YOLO five-class model " << path_ << " (" << o_.yolo_input_width << "x" << o_.yolo_input_height << ")";
    return s.str();
  }
  PixelDetection Detect(const cv::Mat& bgr) override {
    if (bgr.empty() || bgr.type() != CV_8UC3) throw std::invalid_argument("Detect: expected a non-empty CV_8UC3 frame");
    const int iw = o_.yolo_input_width, ih = o_.yolo_input_height;
    const double s = std::min(static_cast<double>(iw) / bgr.cols, static_cast<double>(ih) / bgr.rows);
    const int nw = static_cast<int>(std::lround(bgr.cols * s)), nh = static_cast<int>(std::lround(bgr.rows * s));
    const int px = (iw - nw) / 2, py = (ih - nh) / 2;
    cv::Mat canvas(ih, iw, CV_8UC3, cv::Scalar::all(114));
    cv::resize(bgr, canvas(cv::Rect(px, py, nw, nh)), cv::Size(nw, nh), 0, 0, cv::INTER_LINEAR);
    cv::Mat blob = cv::dnn::blobFromImage(canvas, 1.0 / 255.0, cv::Size(), cv::Scalar(), /*swapRB=*/true, false);
    net_.setInput(blob);
    cv::Mat out = net_.forward();
    if (out.dims != 3) throw std::runtime_error("YOLO model '" + path_ + "': expected a 3-D output [1,N,10] or [1,9,N]");
    const bool v5 = out.size[2] == 10, v8 = !v5 && out.size[1] == 9;
    if (!v5 && !v8) {
      std::ostringstream s;
      s << "YOLO model '" << path_ << "': output shape [" << out.size[0] << "," << out.size[1] << "," << out.size[2]
        << "] is neither [1,N,10] nor [1,9,N] (five classes, docs/detector.md)";
      throw std::runtime_error(s.str());
    }
    const int n = v5 ? out.size[1] : out.size[2];
    const float* d = out.ptr<float>();
    auto at = [&](int box, int field) { return v5 ? d[box * 10 + field] : d[field * n + box]; };
    PixelDetection det;
    for (int k = 0; k < 5; ++k) {
      double best = threshold_;
      int best_i = -1;
      for (int i = 0; i < n; ++i) {
        const double score = v5 ? at(i, 4) * at(i, 5 + k) : at(i, 4 + k);
        if (score > best) best = score, best_i = i;
      }
      if (best_i < 0) continue;
      // Box coordinates are continuous (0 = left edge of pixel 0).
      const cv::Point2d p((at(best_i, 0) - px) / s - 0.5, (at(best_i, 1) - py) / s - 0.5);
      if (p.x < -0.5 || p.y < -0.5 || p.x > bgr.cols - 0.5 || p.y > bgr.rows - 0.5) continue;
      det.points[k] = {p, best, true};
    }
    return det;
  }

 private:
  DetectorOptions o_;
  std::string path_;
  double threshold_ = 0.25;
  cv::dnn::Net net_;
};

// The point-1 refiner around any detector. Crop geometry as
// train/lapose_refiner.py (the two must agree to 0.1 px, train/parity.py):
// a frame of width W is seen at k = reference_width / W crop px per frame
// px, through the integer n×n ROI (n = round(crop / k)) at
// floor(p + 1 − n/2), zero outside the frame, area-resized to crop×crop.
class RefinedDetector final : public PixelDetector {
 public:
  RefinedDetector(std::unique_ptr<PixelDetector> base, const std::string& path,
                  const std::map<std::string, std::string>& meta, int views)
      : base_(std::move(base)), path_(path), views_n_(views) {
    if (Need(meta, "lapose_format", path) != "lapose-refiner-v1")
      throw InputError("refiner '" + path + "': lapose_format '" + meta.at("lapose_format") +
                       "' is not lapose-refiner-v1 (is it a detector? give it as --detector)");
    crop_ = std::stoi(Need(meta, "crop_size", path));
    reference_width_ = std::stod(Need(meta, "reference_width", path));
    max_shift_ = std::stod(Need(meta, "max_shift_px", path));
    if (crop_ < 8 || !(reference_width_ > 0) || !(max_shift_ > 0))
      throw InputError("refiner '" + path + "': implausible crop_size/reference_width/max_shift_px metadata");
    net_ = LoadNet(path);
    // With the batch of views every frame uses.
    views_.assign(views_n_, cv::Mat::zeros(crop_, crop_, CV_8UC3));
    cv::dnn::blobFromImages(views_, blob_, 1.0 / 255.0, cv::Size(), cv::Scalar(), false, false);
    WarmUpOnnxNet(net_, blob_);
  }
  double point_spacing_mm() const override { return base_->point_spacing_mm(); }
  bool has_shaft_mask() const override { return base_->has_shaft_mask(); }
  int rechecked_frames() const override { return base_->rechecked_frames(); }
  void ResetStream() override { base_->ResetStream(); }
  std::string Describe() const override {
    return base_->Describe() + ", point 1 refined by " + path_ + " (" + std::to_string(crop_) + " px crop, " +
           std::to_string(views_n_) + (views_n_ == 1 ? " view)" : " views)");
  }
  PixelDetection Detect(const cv::Mat& bgr) override {
    PixelDetection det = base_->Detect(bgr);
    ShaftPoint& p1 = det.points[0];
    if (!p1.present) return det;
    const double k = reference_width_ / bgr.cols;
    // std::nearbyint rounds half to even, as Python's round() does.
    const int n = std::max(8, static_cast<int>(std::nearbyint(crop_ / k)));
    const int x0 = static_cast<int>(std::floor(p1.px.x + 1.0 - n / 2.0));
    const int y0 = static_cast<int>(std::floor(p1.px.y + 1.0 - n / 2.0));
    roi_.create(n, n, CV_8UC3);
    roi_.setTo(cv::Scalar::all(0));
    const cv::Rect want(x0, y0, n, n), inside = want & cv::Rect(0, 0, bgr.cols, bgr.rows);
    if (inside.empty()) return det;
    bgr(inside).copyTo(roi_(inside - want.tl()));
    if (n != crop_) cv::resize(roi_, crop_img_, cv::Size(crop_, crop_), 0, 0, cv::INTER_AREA);
    const cv::Mat& crop = n != crop_ ? crop_img_ : roi_;
    // Views: the crop and its flips/transposes (ApplyRefinerView), one
    // batch; each view's soft-argmax is mapped back and the points averaged.
    views_.resize(views_n_);
    for (int i = 0; i < views_n_; ++i) ApplyRefinerView(crop, i, &views_[i]);
    cv::dnn::blobFromImages(views_, blob_, 1.0 / 255.0, cv::Size(), cv::Scalar(), /*swapRB=*/false, /*crop=*/false);
    net_.setInput(blob_);
    const cv::Mat out = net_.forward();
    if (out.dims != 4 || out.size[0] != views_n_ || out.size[1] != 1 || out.size[2] != crop_ || out.size[3] != crop_)
      throw std::runtime_error("refiner '" + path_ + "' gave no [views,1,crop,crop] output");
    cv::Point2d c(0, 0);
    for (int i = 0; i < views_n_; ++i) {
      const cv::Mat logits(crop_, crop_, CV_32F, const_cast<float*>(out.ptr<float>(i)));
      c += UndoRefinerView(SoftArgmax(logits), i, crop_);
    }
    c *= 1.0 / views_n_;
    const double f = static_cast<double>(n) / crop_;
    const cv::Point2d refined(x0 + (c.x + 0.5) * f - 0.5, y0 + (c.y + 0.5) * f - 0.5);
    // Farther than max_shift: the tip was not in the crop; keep the detector's.
    if (cv::norm(refined - p1.px) <= max_shift_ * f) p1.px = refined;
    return det;
  }

 private:
  std::unique_ptr<PixelDetector> base_;
  std::string path_;
  int crop_ = 64;
  double reference_width_ = 960, max_shift_ = 20;
  int views_n_ = 1;
  cv::dnn::Net net_;
  cv::Mat roi_, crop_img_, blob_;
  std::vector<cv::Mat> views_;
};

// Applies OrientPointsByShading after the detector (and refiner) it wraps.
class OrientedDetector final : public PixelDetector {
 public:
  OrientedDetector(std::unique_ptr<PixelDetector> base, double min_contrast)
      : base_(std::move(base)), min_contrast_(min_contrast) {}
  double point_spacing_mm() const override { return base_->point_spacing_mm(); }
  bool has_shaft_mask() const override { return base_->has_shaft_mask(); }
  int rechecked_frames() const override { return base_->rechecked_frames(); }
  void ResetStream() override { base_->ResetStream(); }
  std::string Describe() const override {
    return base_->Describe() + cv::format(", points oriented by the dark shaft (%.0f grey levels)", min_contrast_);
  }
  PixelDetection Detect(const cv::Mat& bgr) override {
    PixelDetection det = base_->Detect(bgr);
    OrientPointsByShading(bgr, min_contrast_, &det);
    return det;
  }

 private:
  std::unique_ptr<PixelDetector> base_;
  double min_contrast_;
};

}  // namespace

constexpr double kShaftMaxGrey = 110, kShaftMaxSpread = 60;

bool OrientPointsByShading(const cv::Mat& bgr, double min_contrast, PixelDetection* det) {
  if (!(min_contrast > 0) || bgr.empty() || bgr.type() != CV_8UC3) return false;
  auto& pts = det->points;
  if (!pts[0].present) return false;
  const cv::Point2d p1 = pts[0].px;
  // The scale: one point spacing in px from the nearest present point; the
  // direction: toward the farthest.
  double spacing_px = 0, far_px = 0;
  cv::Point2d far;
  for (int k = 1; k < 5; ++k) {
    if (!pts[k].present) continue;
    const double d = cv::norm(pts[k].px - p1);
    if (spacing_px == 0) spacing_px = d / k;
    if (d > far_px) far_px = d, far = pts[k].px;
  }
  if (!(spacing_px >= 2.0) || !(far_px > 0)) return false;
  const cv::Point2d u = (far - p1) * (1.0 / far_px), n(-u.y, u.x);
  // Medians, not means: the shaft's specular stripe and the jaws'
  // serrations are thin; the window 0.1-0.5 of a spacing (a few mm) stays
  // on the shaft and on the head (measured on the unseen-scope set: it
  // never reflects there; 0.15-0.6 did once).
  struct Side {
    double median = 0, spread = 0;  // grey levels; spread: 90th - 10th percentile
  };
  auto side = [&](double sign, Side* out) {
    std::vector<double> grey;
    constexpr int kSteps = 24;
    for (int i = 0; i < kSteps; ++i) {
      const double t = spacing_px * (0.1 + 0.4 * i / (kSteps - 1));
      for (double c : {-1.5, 0.0, 1.5}) {
        const cv::Point2d q = p1 + sign * t * u + c * n;
        const int x = static_cast<int>(std::lround(q.x)), y = static_cast<int>(std::lround(q.y));
        if (x < 0 || y < 0 || x >= bgr.cols || y >= bgr.rows) continue;
        const cv::Vec3b& b = bgr.at<cv::Vec3b>(y, x);
        grey.push_back(0.114 * b[0] + 0.587 * b[1] + 0.299 * b[2]);
      }
    }
    if (grey.size() < 10) return false;
    std::sort(grey.begin(), grey.end());
    const size_t m = grey.size();
    out->median = grey[m / 2];
    out->spread = grey[(9 * m) / 10] - grey[m / 10];
    return true;
  };
  Side points_side, other_side;
  if (!side(1, &points_side) || !side(-1, &other_side)) return false;
  // Points 2-5 on both sides of point 1 (the network unsure which end is the
  // tip; real frames: 32 of 196 with three or more points, none on the
  // unseen-scope set): kept, the last of them can send the edge and tip
  // search toward the jaws, and the pose comes out reversed. So once the
  // side is settled, no point stays on the other one: left unreflected,
  // those behind point 1 (away from the farthest) are dropped; reflected,
  // those already behind it stay where they are (on the dark side).
  auto behind = [&](int k) { return (pts[k].px - p1).dot(u) <= 0; };
  // The side taken for the shaft must look like one: dark and even (matte
  // insulation). A shiny grey shaft beside a dull head can be the brighter
  // side (held-out-instrument set: 12 of 16 reflections were wrong without
  // this, none with it); a real shaft beside its jaws is ~65 grey with a
  // spread under 40 (in-vivo frames).
  if (!(points_side.median > other_side.median + min_contrast) ||
      !(other_side.median < kShaftMaxGrey && other_side.spread < kShaftMaxSpread)) {
    for (int k = 1; k < 5; ++k)
      if (pts[k].present && behind(k)) pts[k] = ShaftPoint{};
    return false;
  }
  // The shaft leaves the frame on its side more often than not: the first
  // reflected point past the border is pulled back onto it along the line
  // (it still gives the direction), those after it are dropped.
  const cv::Rect2d frame(0, 0, bgr.cols - 1, bgr.rows - 1);
  bool outside = false;
  for (int k = 1; k < 5; ++k) {
    if (!pts[k].present || behind(k)) continue;
    const cv::Point2d q = 2.0 * p1 - pts[k].px;
    if (outside) {
      pts[k] = ShaftPoint{};
    } else if (q.x >= frame.x && q.y >= frame.y && q.x <= frame.br().x && q.y <= frame.br().y) {
      pts[k].px = q;
    } else {
      outside = true;
      // Largest t in [0, 1] with p1 + t (q - p1) inside the frame.
      double t = 1.0;
      const cv::Point2d d = q - p1;
      if (d.x < 0) t = std::min(t, (frame.x - p1.x) / d.x);
      if (d.x > 0) t = std::min(t, (frame.br().x - p1.x) / d.x);
      if (d.y < 0) t = std::min(t, (frame.y - p1.y) / d.y);
      if (d.y > 0) t = std::min(t, (frame.br().y - p1.y) / d.y);
      if (t * cv::norm(d) < 2.0) {
        pts[k] = ShaftPoint{};
      } else {
        pts[k].px = p1 + t * d;
      }
    }
  }
  return true;
}

std::string NeedOnnxMetadata(const std::map<std::string, std::string>& meta, const std::string& key,
                             const std::string& path, const std::string& what, const std::string& trainer) {
  auto it = meta.find(key);
  if (it == meta.end())
    throw InputError(what + " '" + path + "': metadata has no '" + key + "' (re-export it with " + trainer + ")");
  return it->second;
}

cv::dnn::Net LoadOnnxNet(const std::string& path, const std::string& what) {
  RegisterFastLayers();  // before the importer builds any Resize or Convolution layer
  try {
    cv::dnn::Net net = cv::dnn::readNetFromONNX(path);
    net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
    return net;
  } catch (const cv::Exception& e) {
    throw InputError(what + " '" + path + "': OpenCV DNN cannot load it: " + e.msg);
  }
}

std::vector<cv::Mat> WarmUpOnnxNet(cv::dnn::Net& net, const cv::Mat& blob) {
  std::vector<cv::Mat> outs;
  for (int i = 0; i < 2; ++i) {
    net.setInput(blob);
    net.forward(outs, net.getUnconnectedOutLayersNames());
  }
  return outs;
}

std::map<std::string, std::string> ReadOnnxMetadata(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError("model '" + path + "': cannot open");
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string bytes = ss.str();
  std::map<std::string, std::string> meta;
  const bool ok = WalkFields(bytes, [&](int field, const std::string& payload) {
    if (field != 14) return;  // ModelProto.metadata_props
    std::string key, value;
    WalkFields(payload, [&](int f2, const std::string& p2) {
      if (f2 == 1) key = p2;
      if (f2 == 2) value = p2;
    });
    meta[key] = value;
  });
  if (!ok) throw InputError("model '" + path + "': not an ONNX file (malformed protobuf)");
  return meta;
}

namespace {
ShaftPoint DecodeAt(const cv::Mat& heat, int r, double threshold, double max_v, cv::Point max_p) {
  ShaftPoint p;
  p.confidence = Sigmoid(max_v);
  if (p.confidence < threshold) {
    p.confidence = 0;
    return p;
  }
  // Soft-argmax of the logits in the (2r+1)² window, clipped at the border:
  // the decoding the training loss optimises (train/lapose_detector.py).
  const int x0 = std::max(max_p.x - r, 0), x1 = std::min(max_p.x + r, heat.cols - 1);
  const int y0 = std::max(max_p.y - r, 0), y1 = std::min(max_p.y + r, heat.rows - 1);
  double sum = 0, sx = 0, sy = 0;
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      const double w = std::exp(heat.at<float>(y, x) - max_v);
      sum += w;
      sx += w * x;
      sy += w * y;
    }
  p.px = {sx / sum, sy / sum};
  p.present = true;
  return p;
}
}  // namespace

std::array<cv::Point2d, 4> ReadOffsets(const cv::Mat& offsets, const cv::Point2d& p1_in, int stride, double unit_px) {
  CV_Assert(offsets.dims == 4 && offsets.size[1] == 8 && offsets.type() == CV_32F);
  const int h = offsets.size[2], w = offsets.size[3];
  // Cell (i, j) is centred on input pixel ((j + 0.5)·stride − 0.5, ...);
  // beyond the first or last centre the edge cell's value holds (as
  // lapose_detector.sample_offsets reads it in training).
  const double gx = std::clamp((p1_in.x + 0.5) / stride - 0.5, 0.0, w - 1.0);
  const double gy = std::clamp((p1_in.y + 0.5) / stride - 0.5, 0.0, h - 1.0);
  const int x0 = std::min(static_cast<int>(gx), std::max(w - 2, 0)), y0 = std::min(static_cast<int>(gy), std::max(h - 2, 0));
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const double fx = gx - x0, fy = gy - y0;
  auto at = [&](int c) {
    const float* m = offsets.ptr<float>(0, c);
    return (1 - fy) * ((1 - fx) * m[y0 * w + x0] + fx * m[y0 * w + x1]) + fy * ((1 - fx) * m[y1 * w + x0] + fx * m[y1 * w + x1]);
  };
  std::array<cv::Point2d, 4> rel;
  for (int k = 0; k < 4; ++k) rel[k] = cv::Point2d(at(2 * k), at(2 * k + 1)) * unit_px;
  return rel;
}

ShaftPoint DecodeHeatmap(const cv::Mat& heat, int r, double threshold) {
  CV_Assert(heat.type() == CV_32F && !heat.empty());
  double max_v = 0;
  cv::Point max_p;
  cv::minMaxLoc(heat, nullptr, &max_v, nullptr, &max_p);
  return DecodeAt(heat, r, threshold, max_v, max_p);
}

void ApplyRefinerView(const cv::Mat& crop, int view, cv::Mat* out) {
  CV_Assert(view >= 0 && view < 8 && crop.rows == crop.cols);
  // A transposed view gets its own buffer: transposing into a header that
  // shares crop's pixels would transpose the crop in place.
  cv::Mat transposed;
  if (view >= 4) cv::transpose(crop, transposed);
  const cv::Mat& t = view >= 4 ? transposed : crop;
  const bool lr = view & 1, ud = view & 2;
  if (lr && ud) cv::flip(t, *out, -1);
  else if (lr) cv::flip(t, *out, 1);
  else if (ud) cv::flip(t, *out, 0);
  else *out = t;  // a header, no copy: the refiner reads its views at once
}

cv::Point2d UndoRefinerView(cv::Point2d p, int view, int crop) {
  if (view & 2) p.y = crop - 1 - p.y;
  if (view & 1) p.x = crop - 1 - p.x;
  if (view >= 4) std::swap(p.x, p.y);
  return p;
}

cv::Point2d SoftArgmax(const cv::Mat& logits) {
  CV_Assert(logits.type() == CV_32F && !logits.empty());
  double max_v = 0;
  cv::minMaxLoc(logits, nullptr, &max_v);
  double sum = 0, sx = 0, sy = 0;
  for (int y = 0; y < logits.rows; ++y) {
    const float* row = logits.ptr<float>(y);
    for (int x = 0; x < logits.cols; ++x) {
      const double w = std::exp(row[x] - max_v);
      sum += w;
      sx += w * x;
      sy += w * y;
    }
  }
  return {sx / sum, sy / sum};
}

size_t TipPeakOnTheShaft(const std::vector<ShaftPoint>& tip_peaks, const cv::Point2d& far_px, double margin_logit) {
  if (tip_peaks.size() < 2 || !tip_peaks[0].present || !(margin_logit > 0)) return 0;
  auto logit = [](double c) { return std::log(c / (1.0 - c)); };
  const cv::Point2d b = tip_peaks[0].px, d = far_px - b;
  const double len2 = d.dot(d), len = std::sqrt(len2);
  if (len <= 1) return 0;
  for (size_t j = 1; j < tip_peaks.size(); ++j) {
    const ShaftPoint& q = tip_peaks[j];
    if (!q.present || logit(q.confidence) < logit(tip_peaks[0].confidence) - margin_logit) continue;
    // 5 % to 60 % of the way to the far end, off the line by at most 20 px
    // + 5 % of the distance along it (points 2-5 give the line to a few degrees).
    const cv::Point2d rel = q.px - b;
    const double t = rel.dot(d) / len2, off = std::abs(rel.cross(d)) / len;
    if (t > 0.05 && t < 0.6 && off <= 20.0 + 0.05 * t * len) return j;
  }
  return 0;
}

std::vector<ShaftPoint> DecodeHeatmapPeaks(const cv::Mat& heat, int r, double threshold, double min_separation_cells,
                                           int max_peaks) {
  CV_Assert(heat.type() == CV_32F && !heat.empty());
  std::vector<ShaftPoint> peaks;
  cv::Mat allowed(heat.size(), CV_8U, cv::Scalar(255));
  const int radius = std::max(1, static_cast<int>(std::ceil(min_separation_cells)));
  while (static_cast<int>(peaks.size()) < max_peaks) {
    double max_v = 0;
    cv::Point max_p(-1, -1);
    cv::minMaxLoc(heat, nullptr, &max_v, nullptr, &max_p, allowed);
    if (max_p.x < 0) break;
    const ShaftPoint p = DecodeAt(heat, r, threshold, max_v, max_p);
    if (!p.present) break;
    peaks.push_back(p);
    cv::circle(allowed, max_p, radius, cv::Scalar(0), cv::FILLED);
  }
  return peaks;
}

std::unique_ptr<PixelDetector> MakePixelDetector(const DetectorOptions& o) {
  o.Check();
  const std::string path = ResolveModelPath(o.model);
  if (!fs::is_regular_file(path))
    throw InputError("model '" + path + "' not found (give --detector PATH.onnx, or 'model' for the shipped one)");
  // OpenCV's thread count is process-wide: set once here, not per frame.
  if (o.threads > 0) cv::setNumThreads(o.threads);
  const auto meta = ReadOnnxMetadata(path);
  std::string format = o.format;
  if (format == "auto") format = meta.count("lapose_format") ? "heatmap" : "yolo";
  std::unique_ptr<PixelDetector> det;
  if (format == "heatmap") {
    det = std::make_unique<HeatmapDetector>(o, path, meta);
  } else {
    // A YOLO model's boxes would need their own averaging over views; rather
    // than ignore the option, say so.
    if (o.detector_views != 1)
      throw InputError("--detector-views " + std::to_string(o.detector_views) + ": views are for lapose heatmap models; '" +
                       path + "' is run as a YOLO-style model (give --detector-views 1)");
    det = std::make_unique<YoloDetector>(o, path);
  }
  if (o.refiner != "none") {
    const std::string refiner = ResolveModelPath(o.refiner, "lapose-refiner.onnx");
    if (!fs::is_regular_file(refiner))
      throw InputError("refiner '" + refiner + "' not found (give --refiner PATH.onnx, 'model' for the shipped one, "
                       "or 'none')");
    det = std::make_unique<RefinedDetector>(std::move(det), refiner, ReadOnnxMetadata(refiner), o.refiner_views);
  }
  if (o.orient_min_contrast > 0) det = std::make_unique<OrientedDetector>(std::move(det), o.orient_min_contrast);
  return det;
}

}  // namespace lapose
