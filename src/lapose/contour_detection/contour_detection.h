// Module 2 of the reference paper (Sec. III-B2): an edge image F' of the shaft.
//
// kCannyPaper is the paper's Canny variant exactly as written: median blur
// (k = 25) of the colour frame, linear blending ×1.2, greyscale, Canny with
// hysteresis 120/130; the same again with blending ×3; the two edge maps OR-ed.
// It filters the whole frame (≈100 ms at 1920×1080 on a 2-core CPU, almost all
// in the colour median).
//
// kCannyFast gives the same edges where the edge search looks: it filters
// only the box around the detected shaft points plus the search margin (with
// padding for the median's footprint, so pixels inside the box see the same
// neighbourhood as in the full frame), and it takes the median of the grey
// image instead of each colour channel (one channel instead of three; grey of
// a blend equals a blend of grey up to rounding and saturation). Outside the
// box F' is empty. `lapose eval --sweep` measures both variants' pose errors.
//
// Thread-compatible; single-threaded.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace lapose {

// kMask: F' = the outline of a given shaft mask (a segmentation: the ground
// truth's in evaluation, a learned one later) — the paper's segmentation
// variant, with the mask supplied instead of computed.
// kCannyChroma (beyond the paper): Canny on the colourfulness (Lab chroma,
// and saturation = chroma relative to lightness) instead of the brightness.
// The shaft and its specular stripe are both achromatic, so the stripe
// leaves no edge; tissue stays coloured in the tool's shadow, so the shaft's
// outline survives where brightness cannot tell shaft from shadow. Needs
// coloured surroundings: in a box that is mostly grey or black it adds
// brightness edges to the colour edges, and where the shaft passes over an
// achromatic part of the scene the edge stage adds them (AddBrightnessEdges).
// kSegmentation: the paper's FasterSAM segmentation variant, with our own
// network's shaft mask: kCannyChroma's edges kept only near the mask's
// outline (the mask, from a half-resolution map, is up to ~10 px off at
// 1080p; the image edges are not), the outline itself where the image has
// none.
enum class ContourVariant { kCannyPaper, kCannyFast, kMask, kCannyChroma, kSegmentation };
// kMask and kSegmentation take a mask instead of the frame.
inline bool UsesMask(ContourVariant v) { return v == ContourVariant::kMask || v == ContourVariant::kSegmentation; }
const char* ContourVariantName(ContourVariant v);
ContourVariant ParseContourVariant(const std::string& name);  // throws InputError

struct ContourOptions {
  ContourVariant variant = ContourVariant::kCannyChroma;
  int median_ksize = 25;       // odd, px
  double blend_low = 1.2;      // first brightness gain
  double blend_high = 3.0;     // second, brighter copy (robustness to lighting)
  double canny_low = 120.0;    // hysteresis thresholds
  double canny_high = 130.0;
  // kCannyFast: margin around the shaft points' bounding box (px). Must cover
  // the edge search: at least its λ_shift plus the 5-px intensity kernel.
  double roi_margin_px = 90.0;
  // kCannyChroma: gain on the chroma |a| + |b| before Canny, and its thresholds.
  double chroma_gain = 3.0;
  double chroma_canny_low = 40.0;
  double chroma_canny_high = 80.0;
  // Saturation map = chroma · 100 / (L + saturation_eps), L in 0..255: eps
  // (grey levels) keeps the ratio from exploding in near-black pixels.
  double saturation_eps = 20.0;
  // Filter the colour maps at half size (see contour_detection.cc): 6× faster,
  // same pose accuracy on the standard benchmark (docs/geometry-pipeline.md).
  bool chroma_half_resolution = true;
  // AddBrightnessEdges' Canny thresholds: lower than the paper's, because the
  // edges it must find are faint (a grey shaft's shaded rim 10-20 grey levels
  // above the black box floor). Benchmark, 300 frames: 30/60 gave a pose on
  // every frame at mean depth error 1.92 mm; 120/130 on 95 % (1.94 mm);
  // 60/120 2.09 mm; 15/30 1.96 mm.
  double second_chance_canny_low = 30.0;
  double second_chance_canny_high = 60.0;
  // Below this median chroma (|a| + |b|, Lab units) in the box the
  // surroundings are mostly grey or black and kCannyChroma adds kCannyFast's
  // brightness edges to its colour edges.
  double min_median_chroma = 6.0;
  // kSegmentation: image edges count within this distance of the learned
  // mask's outline (px; the mask comes from a half-resolution map, 10 px
  // cells at 1080p, and misses dark shaft sides in shadow by up to ~15 px) ...
  double segmentation_band_px = 20.0;
  // ... unless fewer than this fraction of the outline has image edges near
  // it; then the outline itself is used.
  double segmentation_min_edge_fraction = 0.3;
  void Check() const;
};

struct ContourResult {
  cv::Mat edges;  // CV_8U, 255 on edges, same size as the frame
  cv::Rect roi;   // the area that was filtered (the whole frame for kCannyPaper)
  bool brightness_added = false;  // AddBrightnessEdges ran
  // kSegmentation: where edges may lie (255 within segmentation_band_px of
  // the learned outline), roi-sized; AddBrightnessEdges keeps to it too.
  // Empty for the other variants.
  cv::Mat band;
};

class ContourDetector {
 public:
  explicit ContourDetector(const ContourOptions& options);
  // OpenCV builds its Lab tables on the first BGR -> Lab conversion (~170 ms
  // here, once per process). The tracker calls this before its first frame,
  // where that time would hold up the pipeline (a live run dropped the frames
  // that arrived meanwhile). Cheap after the first call; thread-safe.
  static void WarmUp();
  // `points`: the present shaft points (px); kCannyFast needs at least one.
  // `grey` (optional): the frame already in grey levels, so the fast variant
  // does not convert it again.
  ContourResult Process(const cv::Mat& bgr, const std::vector<cv::Point2d>& points,
                        const cv::Mat& grey = cv::Mat()) const;
  // kMask: the outline of `shaft_mask` (non-zero on the shaft, CV_8U, frame size).
  ContourResult ProcessMask(const cv::Mat& shaft_mask) const;
  // kSegmentation: the Canny edges of the frame near the outline of the
  // learned mask (see segmentation_band_px), within PointsBox. `shaft_mask`:
  // CV_8U, frame size; only its part in PointsBox is read.
  // The box the Canny variants (and kSegmentation) filter: the points'
  // bounding box plus roi_margin_px, clipped to the frame.
  cv::Rect PointsBox(const std::vector<cv::Point2d>& points, cv::Size frame_size) const;
  ContourResult ProcessSegmentation(const cv::Mat& bgr, const cv::Mat& shaft_mask,
                                    const std::vector<cv::Point2d>& points, const cv::Mat& grey = cv::Mat()) const;
  // kCannyChroma's second chance: OR brightness edges (kCannyFast's filtering,
  // second_chance_canny_* thresholds), over the same box, into `contour`
  // (from the grey frame alone). The edge stage calls
  // it when the chroma edges hold no shaft-wide pair: a grey shaft against
  // an achromatic part of the scene (the dark box floor, a grey wall) has a
  // brightness edge and no chroma edge there.
  void AddBrightnessEdges(const cv::Mat& grey, ContourResult* contour) const;
  const ContourOptions& options() const { return o_; }

 private:
  // The outline of `shaft_mask` within `within` (frame coordinates).
  ContourResult Outline(const cv::Mat& shaft_mask, const cv::Rect& within) const;
  ContourResult CannyInRoi(const cv::Mat& bgr, const cv::Rect& roi, const cv::Mat& grey) const;
  // The paper's brightness steps on a grey patch: median, the two blends,
  // Canny on each with these thresholds, OR-ed.
  cv::Mat BrightnessCanny(const cv::Mat& grey, double canny_low, double canny_high) const;
  ContourOptions o_;
};

}  // namespace lapose
