#include "lapose/edge_detection/edge_refiner.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "lapose/pixel_detection/pixel_detection.h"  // ResolveModelPath and the ONNX helpers
#include "lapose/util/error.h"

namespace lapose {

void EdgeRefinerOptions::Check() const {
  if (model.empty()) throw InputError("--edge-refiner: give 'model', 'none' or PATH.onnx");
  if (strips_per_side < 2 || strips_per_side > 64) throw InputError("edge_refiner.strips_per_side must be in [2, 64]");
  if (!(tip_margin_widths >= 0)) throw InputError("edge_refiner.tip_margin_widths must be >= 0 (pair widths)");
  if (!(border_px >= 0)) throw InputError("edge_refiner.border_px must be >= 0 (px)");
  if (!(max_span_widths == 0 || max_span_widths >= tip_margin_widths + 1))
    throw InputError("edge_refiner.max_span_widths must be 0 (the strips reach the side's base end) or at least "
                     "tip_margin_widths + 1 (pair widths from the tip)");
  if (min_strips < 1 || min_strips > strips_per_side)
    throw InputError("edge_refiner.min_strips must be in [1, strips_per_side]");
  if (!(max_move_px > 0)) throw InputError("edge_refiner.max_move_px must be > 0 (px)");
  if (passes < 1 || passes > 4) throw InputError("edge_refiner.passes must be in [1, 4]");
  if (!(repeat_move_px >= 0)) throw InputError("edge_refiner.repeat_move_px must be >= 0 (px)");
  if (small_frame_model.empty())
    throw InputError("--edge-refiner-small: give 'model', 'none' or PATH.onnx");
  if (!(small_frame_min_upscale >= 1))
    throw InputError("--edge-refiner-small-min-upscale (config edge_refiner.small_frame_min_upscale) must be >= 1 "
                     "(the working width over the frame's width)");
}

void EdgeRefinerOptions::NamedWithoutSmallFrameModel() {
  if (model != "model") small_frame_model = "none";
}

bool EdgeRefinerOptions::UsesSmallFrameModel(double upscale) const {
  return model != "none" && small_frame_model != "none" && upscale >= small_frame_min_upscale;
}

std::string EdgeRefinerOptions::SmallFrameModelPath() const {
  return small_frame_model == "none" ? small_frame_model
                                     : ResolveModelPath(small_frame_model, "lapose-edge-refiner-small.onnx");
}

EdgeRefinerOptions EdgeRefinerOptions::ForUpscale(double upscale) const {
  EdgeRefinerOptions o = *this;
  if (UsesSmallFrameModel(upscale)) o.model = SmallFrameModelPath();
  return o;
}

struct EdgeRefiner::Impl {
  EdgeRefinerOptions o;
  std::string path;
  int along = 0, across = 0;
  double max_offset_px = 0;
  // A paired model (metadata paired = 1) also sees the opposite side: its
  // input is the opposite side's strip, then the side's own, side by side.
  bool paired = false;
  cv::dnn::Net net;
  // One pass: strips across the `active` sides, the network, the fits;
  // moves those sides (by at most max_offset_px at either end).
  EdgeRefinement Once(const cv::Mat& bgr, const CameraModel* camera, ImageSegment* left, ImageSegment* right,
                      const bool active[2]);
};

namespace {
std::string NeedKey(const std::map<std::string, std::string>& meta, const std::string& key, const std::string& path) {
  return NeedOnnxMetadata(meta, key, path, "edge refiner", "train/train_edge_refiner.py --export-only");
}

struct SidePlan {
  cv::Point2d tip, t, n;
  double length = 0;
  std::vector<double> s;  // along-positions of its strips (px from the tip end)
  std::vector<cv::Point2d> opposite;  // a paired model's: each strip's opposite centre (OppositeStripCentre)
};
}  // namespace

EdgeRefiner::EdgeRefiner(const EdgeRefinerOptions& options) : impl_(std::make_unique<Impl>()) {
  options.Check();
  Impl& m = *impl_;
  m.o = options;
  m.path = ResolveModelPath(options.model, "lapose-edge-refiner.onnx");
  if (!std::filesystem::exists(m.path))
    throw InputError("edge refiner '" + m.path + "': no such file (give --edge-refiner, or --edge-refiner-small for frames upscaled to the working width, model, none or PATH.onnx)");
  const auto meta = ReadOnnxMetadata(m.path);
  const std::string format = NeedKey(meta, "lapose_format", m.path);
  if (format != "lapose-edge-refiner-v1")
    throw InputError("edge refiner '" + m.path + "': lapose_format '" + format +
                     "' is not lapose-edge-refiner-v1 (a detector goes to --detector, a point-1 refiner to --refiner)");
  m.along = std::stoi(NeedKey(meta, "strip_along", m.path));
  m.across = std::stoi(NeedKey(meta, "strip_across", m.path));
  m.max_offset_px = std::stod(NeedKey(meta, "max_offset_px", m.path));
  if (m.along < 2 || m.across < 8 || !(m.max_offset_px > 0))
    throw InputError("edge refiner '" + m.path + "': implausible strip_along/strip_across/max_offset_px metadata");
  // Models before the paired form carry no such key: single strips.
  const auto paired = meta.find("paired");
  if (paired != meta.end() && paired->second != "0" && paired->second != "1")
    throw InputError("edge refiner '" + m.path + "': metadata paired is '" + paired->second + "', not 0 or 1");
  m.paired = paired != meta.end() && paired->second == "1";
  m.net = LoadOnnxNet(m.path, "edge refiner");
  // With both sides' strips in a batch, as most frames run it.
  const std::vector<cv::Mat> strips(2 * m.o.strips_per_side,
                                    cv::Mat::zeros(m.along, (m.paired ? 2 : 1) * m.across, CV_8UC3));
  WarmUpOnnxNet(m.net, cv::dnn::blobFromImages(strips, 1.0 / 255.0, cv::Size(), cv::Scalar(), false, false, CV_32F));
}

EdgeRefiner::~EdgeRefiner() = default;

const std::string& EdgeRefiner::path() const { return impl_->path; }

EdgeRefinement EdgeRefiner::Refine(const cv::Mat& bgr, ImageSegment* left, ImageSegment* right,
                                   const CameraModel* camera) {
  CV_Assert(bgr.type() == CV_8UC3);
  const EdgeRefinerOptions& o = impl_->o;
  ImageSegment* sides[2] = {left, right};
  const ImageSegment start[2] = {*left, *right};
  EdgeRefinement total;
  bool active[2] = {true, true};
  for (int pass = 0; pass < o.passes && (active[0] || active[1]); ++pass) {
    const EdgeRefinement r = impl_->Once(bgr, camera, left, right, active);
    for (int k = 0; k < 2; ++k) {
      if (!active[k]) continue;
      active[k] = false;
      if (!r.moved[k]) continue;
      total.moved[k] = true;
      total.move_px[k][0] += r.move_px[k][0];
      total.move_px[k][1] += r.move_px[k][1];
      // A side that moved far was looked at off centre, where the network
      // is least precise: look again from where it landed.
      active[k] = std::max(std::abs(r.move_px[k][0]), std::abs(r.move_px[k][1])) > o.repeat_move_px;
    }
  }
  for (int k = 0; k < 2; ++k) {
    if (std::abs(total.move_px[k][0]) <= o.max_move_px && std::abs(total.move_px[k][1]) <= o.max_move_px) continue;
    *sides[k] = start[k];  // the strips saw something other than this side
    total.moved[k] = false;
    total.move_px[k][0] = total.move_px[k][1] = 0;
  }
  return total;
}

std::vector<double> StripStationsPx(double side_length_px, double pair_width_px, const EdgeRefinerOptions& o) {
  std::vector<double> s;
  if (!(side_length_px > 0) || !(pair_width_px >= 0)) return s;
  const double s0 = std::min(o.tip_margin_widths * pair_width_px, side_length_px);
  const double end = o.max_span_widths > 0 ? std::min(side_length_px, std::max(o.max_span_widths * pair_width_px, s0))
                                           : side_length_px;
  for (int i = 0; i < o.strips_per_side; ++i) s.push_back(s0 + (i + 0.5) / o.strips_per_side * (end - s0));
  return s;
}

bool OppositeStripCentre(const ImageSegment& other, const cv::Point2d& c, cv::Point2d* foot) {
  const cv::Point2d d = other.base_px - other.tip_px;
  const double length = std::hypot(d.x, d.y);
  if (!(length > 0)) return false;
  const cv::Point2d t = d / length;
  const double along = (c - other.tip_px).dot(t);
  *foot = other.tip_px + along * t;
  return along >= 0 && along <= length;
}

EdgeRefinement EdgeRefiner::Impl::Once(const cv::Mat& bgr, const CameraModel* camera, ImageSegment* left,
                                       ImageSegment* right, const bool active[2]) {
  const Impl& m = *this;
  EdgeRefinement out;
  ImageSegment* sides[2] = {left, right};
  SidePlan plan[2];
  const double x_hi = bgr.cols - 1 - m.o.border_px, y_hi = bgr.rows - 1 - m.o.border_px;
  const auto in_frame = [&](const cv::Point2d& c) {
    return c.x >= m.o.border_px && c.x <= x_hi && c.y >= m.o.border_px && c.y <= y_hi;
  };
  // Both sides' directions (a paired model looks across at an inactive side
  // too), then the active sides' stations.
  for (int k = 0; k < 2; ++k) {
    const ImageSegment& seg = *sides[k];
    const ImageSegment& other = *sides[1 - k];
    SidePlan& p = plan[k];
    const cv::Point2d d = seg.base_px - seg.tip_px;
    p.length = std::hypot(d.x, d.y);
    if (!(p.length > 1)) continue;
    p.tip = seg.tip_px;
    p.t = d / p.length;
    p.n = cv::Point2d(-p.t.y, p.t.x);
    const cv::Point2d to_other = 0.5 * (other.tip_px + other.base_px) - 0.5 * (seg.tip_px + seg.base_px);
    if (p.n.dot(to_other) < 0) p.n = -p.n;
  }
  for (int k = 0; k < 2; ++k) {
    SidePlan& p = plan[k];
    if (!active[k] || !(p.length > 1)) continue;
    if (m.paired && !(plan[1 - k].length > 1)) continue;
    const double width = std::abs((sides[1 - k]->tip_px - p.tip).dot(p.n));
    for (double s : StripStationsPx(p.length, width, m.o)) {
      const cv::Point2d c = p.tip + s * p.t;
      if (!in_frame(c)) continue;
      cv::Point2d foot;
      if (m.paired && !(OppositeStripCentre(*sides[1 - k], c, &foot) && in_frame(foot))) continue;
      p.s.push_back(s);
      if (m.paired) p.opposite.push_back(foot);
    }
    if (static_cast<int>(p.s.size()) < m.o.min_strips) {
      p.s.clear();
      p.opposite.clear();
    }
  }
  // Both sides' strips in one batch.
  std::vector<cv::Mat> strips;
  cv::Mat map_x(m.along, m.across, CV_32F), map_y(m.along, m.across, CV_32F);
  const auto cut = [&](const cv::Point2d& c, const SidePlan& p) {
    for (int i = 0; i < m.along; ++i) {
      for (int j = 0; j < m.across; ++j) {
        const double a = i - (m.along - 1) / 2.0, b = j - (m.across - 1) / 2.0;
        map_x.at<float>(i, j) = static_cast<float>(c.x + a * p.t.x + b * p.n.x);
        map_y.at<float>(i, j) = static_cast<float>(c.y + a * p.t.y + b * p.n.y);
      }
    }
    cv::Mat strip;
    cv::remap(bgr, strip, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    return strip;
  };
  for (int k = 0; k < 2; ++k) {
    for (size_t i = 0; i < plan[k].s.size(); ++i) {
      const cv::Mat own = cut(plan[k].tip + plan[k].s[i] * plan[k].t, plan[k]);
      if (!m.paired) {
        strips.push_back(own);
        continue;
      }
      cv::Mat pair;
      cv::hconcat(cut(plan[k].opposite[i], plan[1 - k]), own, pair);
      strips.push_back(pair);
    }
  }
  if (strips.empty()) return out;
  const cv::Mat blob = cv::dnn::blobFromImages(strips, 1.0 / 255.0, cv::Size(), cv::Scalar(), false, false, CV_32F);
  net.setInput(blob);
  const cv::Mat pred = net.forward().reshape(1, static_cast<int>(strips.size()));  // N × 2
  int row = 0;
  for (int k = 0; k < 2; ++k) {
    const SidePlan& p = plan[k];
    std::vector<double> s, off, w;
    for (double sk : p.s) {
      const double o = pred.at<float>(row, 0);
      const double b = std::exp(std::clamp(static_cast<double>(pred.at<float>(row, 1)), -4.0, 4.0));
      ++row;
      if (!(std::abs(o) <= m.max_offset_px)) continue;  // the strip did not hold the side
      s.push_back(sk);
      off.push_back(o);
      w.push_back(1.0 / (b * b));
    }
    const int n = static_cast<int>(s.size());
    if (n < m.o.min_strips) continue;
    // The line is fitted where straight 3D edges are straight: in the
    // undistorted image. A shaft edge is a curve in a distorted frame (up to
    // 3 px of sagitta over a 600-900 px side under the test scope's k1 =
    // -0.09, 4 px under -0.12; none on a line through the image centre), and
    // a straight fit there, whose ends the pose then undistorts, misplaces the
    // ends by part of that sagitta, unequally on the two sides: a tilt
    // error of the axis toward the camera (measured in models/README.md,
    // "Edge refiner"). Without distortion (or without a camera) this frame
    // is the strips' own and the fit is the same.
    const bool undistort = m.o.undistorted_fit && camera != nullptr && camera->HasDistortion();
    const cv::Point2d base = p.tip + p.length * p.t;
    // The side's two ends, then each strip's silhouette point.
    std::vector<cv::Point2d> pts = {p.tip, base};
    for (int i = 0; i < n; ++i) pts.push_back(p.tip + s[i] * p.t + off[i] * p.n);
    if (undistort) pts = camera->UndistortPixels(pts);
    const cv::Point2d a0 = pts[0], b0 = pts[1];
    const double len_u = cv::norm(b0 - a0);
    if (!(len_u > 1)) continue;
    const cv::Point2d t_u = (b0 - a0) / len_u;
    cv::Point2d n_u(-t_u.y, t_u.x);
    if (n_u.dot(p.n) < 0) n_u = -n_u;
    std::vector<double> su(n), du(n);
    for (int i = 0; i < n; ++i) {
      const cv::Point2d q = pts[2 + i] - a0;
      su[i] = q.dot(t_u);
      du[i] = q.dot(n_u);
    }
    // Offset along the side as a line in s, weighted by the network's own
    // scale and Huber-reweighted (1 px): a strip on the head or on another
    // object is outvoted, not averaged in. Over a short span the tilt is
    // not measurable and the side only shifts.
    const bool fit_tilt = s.back() - s.front() > 2.0 * m.along;
    double alpha = 0, beta = 0, s_mean = 0;
    std::vector<double> rw = w;
    for (int iter = 0; iter < 4; ++iter) {
      double sw = 0, ss = 0;
      for (int i = 0; i < n; ++i) sw += rw[i], ss += rw[i] * su[i];
      s_mean = ss / sw;
      double so = 0, sso = 0, s2 = 0;
      for (int i = 0; i < n; ++i) {
        so += rw[i] * du[i];
        sso += rw[i] * (su[i] - s_mean) * du[i];
        s2 += rw[i] * (su[i] - s_mean) * (su[i] - s_mean);
      }
      alpha = so / sw;
      beta = fit_tilt && s2 > 0 ? sso / s2 : 0.0;
      for (int i = 0; i < n; ++i) {
        const double r = std::abs(du[i] - alpha - beta * (su[i] - s_mean));
        rw[i] = w[i] * (r > 1.0 ? 1.0 / r : 1.0);
      }
    }
    // The fitted line's points beside the old ends, back in the frame.
    cv::Point2d tip_new = a0 + (alpha + beta * (0.0 - s_mean)) * n_u;
    cv::Point2d base_new = b0 + (alpha + beta * (len_u - s_mean)) * n_u;
    if (undistort) tip_new = camera->DistortPixel(tip_new), base_new = camera->DistortPixel(base_new);
    const double move_tip = (tip_new - p.tip).dot(p.n);
    const double move_base = (base_new - base).dot(p.n);
    if (!(std::abs(move_tip) <= m.max_offset_px && std::abs(move_base) <= m.max_offset_px)) continue;
    sides[k]->tip_px = tip_new;
    sides[k]->base_px = base_new;
    out.moved[k] = true;
    out.move_px[k][0] = move_tip;
    out.move_px[k][1] = move_base;
  }
  return out;
}

std::unique_ptr<EdgeRefiner> MakeEdgeRefiner(const EdgeRefinerOptions& options) {
  options.Check();
  if (options.model == "none") return nullptr;
  return std::make_unique<EdgeRefiner>(options);
}

}  // namespace lapose
