// Module 3 of the reference paper (Sec. III-B3, Algorithm 1): the two shaft
// edge lines, by a shift-rotate search over line segments scored on the edge
// image F'.
//
// From the best-fit line through the shaft points (angle θ_initial), segments
// start at X1 shifted sideways by k·λ_shift-step up to λ_shift on each side,
// tilted by θ_initial − θ_rotate/2 + k·θ_rotate-step, and run toward the handle
// for the length of the detected points. A segment's score is the mean over its
// unit-spaced samples of the inverse-distance-weighted F' intensity in the
// window ⌊x⌋−4..⌊x⌋+5 × ⌊y⌋−4..⌊y⌋+5 (the paper's formula; its text calls it
// 9×9, its sums run over 10×10). Per side, the best-fit line of the five best
// segments is the edge.
//
// Two implementations of the same arithmetic:
// - kLiteral builds the paper's sets (S_θ, S_X, S_line-segments, S_n-samples,
//   S_X-samples, S_X-intensity) and loops over them as written;
// - kFast scores segments on the fly, and skips a sample whose window holds
//   no edge pixel (found with an integral image): its intensity is exactly 0.
//   Other samples are summed in the same order, so the scores, and the lines,
//   are bit-identical (tested);
// - kMap evaluates the intensity formula once per pixel centre (splatting each
//   edge pixel's inverse-distance weights), resamples that map once into the
//   search's frame (rows along the initial line, columns across it), and
//   scores all shifts of one tilt together: for a given tilt and sample index
//   every shift shares the same interpolation weights, so a segment's score is
//   a sum of contiguous, vectorisable rows. It approximates the formula between
//   pixel centres (bilinearly, instead of its spikes near edge pixels), so its
//   lines are close to, not identical with, the others' (tested: within 1 px).
// Beyond the paper, `subpixel_refine` fits each line to the sub-pixel
// positions of the strongest step across it, located on linear light
// (depth comes from the apparent width, so tenths of a pixel matter).
//
// Left/right: the viewer's left/right looking from point 1 toward the handle.
// Thread-compatible; single-threaded.
#pragma once

#include <array>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "lapose/pose_estimation/pose_estimation.h"

namespace lapose {

enum class EdgeSearchImpl { kLiteral, kFast, kMap };

struct EdgeSearchOptions {
  // Full range of tilts searched around θ_initial (deg) and its step (deg).
  double theta_rotate_deg = 6.0;
  double theta_rotate_step_deg = 0.5;
  // Sideways search on each side of X1 (px) and its step (px).
  double lambda_shift_px = 75.0;
  double lambda_shift_step_px = 1.0;
  EdgeSearchImpl impl = EdgeSearchImpl::kMap;
  // Segments shorter than this are not searched (px).
  double min_length_px = 30.0;
  // A side whose best score is below this has no edge (fraction of full intensity).
  double min_score = 0.02;
  // Beyond the paper: keep only edge pixels whose grey-level gradient points
  // away from the shaft points' line (dark shaft inside, brighter surround
  // outside). This removes the edges of the specular stripe that the scope's
  // light paints along the shaft (bright inside, so the opposite polarity),
  // which the paper's ×3 brightened Canny picks up strongly. Needs `grey`.
  bool polarity_filter = false;
  // Beyond the paper: choose the two edges together, as the pair of strong
  // candidates most symmetric about the shaft points' line (the points lie on
  // the projected axis, and so midway between the true edges). A shadow or a
  // tissue edge next to the shaft is strong but breaks the symmetry. Off: each
  // side takes its own five best segments, as in the paper.
  bool pair_by_symmetry = true;
  // Candidates per side: distinct edges (local maxima over the shifts) scoring
  // at least this fraction of the side's best.
  double pair_min_relative_score = 0.1;
  // Cost of a pair = asymmetry (px) + pair_score_weight_px × (1 − relative score), per side.
  double pair_score_weight_px = 30.0;
  // The asymmetry is measured at the pair's two ends: at the tip, about
  // point 1 (which the refiner places to about 1 px), and at the base, about
  // the points' line there, which rests on points 2-5 (less certain: on an
  // instrument unlike the training set's they can lie 10-15 px off the axis,
  // and the true pair then looked more asymmetric than a stripe edge's).
  // The base's share of the asymmetry is weighted by this (1: both alike).
  // Learned points, mean depth error / orientation: held-out instruments
  // 0.56 mm 0.30° at 1, 0.48 mm 0.32° at 0.5 (0.25: 0.48 mm 0.32°);
  // benchmark 0.26 mm at both, 0.58° → 0.56°; replicate sets within 0.01 mm.
  // Oracle points (spacing used) choose by reprojection and are unchanged.
  double pair_base_asymmetry_weight = 0.5;
  // How many runner-up pairs to return (EdgeSearchResult::alternatives).
  int max_alternatives = 15;
  // When one side's best score is below this fraction of the other's (a dark
  // shaft against dark, shadowed tissue leaves almost no edge), that side
  // starts from the strong side's mirror image about the points' line and is
  // found by the sub-pixel refinement. 0 disables.
  double weak_side_ratio = 0.4;
  // Refine each line to sub-pixel precision against the grey image.
  bool subpixel_refine = true;
  // Half-width of the refinement's search across the line (px): for a line the
  // search found, and for one that came from the mirror rule (less certain).
  double refine_band_px = 3.0;
  double refine_band_mirrored_px = 6.0;
  // A step counts if it is at least this fraction of the band's strongest.
  double refine_min_relative_step = 0.15;
  // The refinement locates each step on linear light, grey^refine_gamma
  // (2.2: sRGB / BT.709 video; 1: the grey levels as they are). A blurred
  // step is symmetric only in light; in gamma-encoded levels its steepest
  // point moves toward the darker side (benchmark: the shaft came out
  // 0.35 px too narrow, about 1 % in depth).
  double refine_gamma = 2.2;
  // Beyond the paper: a side that lies on its own soft shadow's border. With
  // the light beside the scope, the shaft's shadow shows as a dark band
  // along one side whose outer border is a ramp several px wide, and the
  // refinement's steepest step lands on that ramp, outside the shaft (the
  // pair too wide: depth errors of 5-15 mm). Across such a side, walking
  // inward from the line, the grey profile falls gradually (no single
  // 1-px step holding half the fall) by at least ramp_foot_min_rise grey
  // levels to a minimum at least ramp_foot_min_inward_px inside the line;
  // the shaft's true side lies ramp_foot_offset_px outward of that minimum
  // (the dark rim or the umbra's start; measured on the replicate test
  // sets: 2-4 px). Where a quarter of the side shows that, the side moves
  // parallel to itself by the median of those positions — only when that
  // centres the pair on the points' line by ramp_foot_min_centring_px or
  // more (the points lie on the axis; a true side left alone), and never
  // below the width bound. A sharp side has its minimum within 1-3 px of
  // the line and stays. 0 disables.
  double ramp_foot_min_rise = 15.0;          // grey levels
  double ramp_foot_min_inward_px = 4.5;      // px
  double ramp_foot_max_inward_px = 16.0;     // px, and at most 0.3 × the pair's width
  double ramp_foot_offset_px = 3.0;          // px
  double ramp_foot_min_centring_px = 0.3;    // px
  void Check() const;
};

struct EdgeSearchResult {
  bool ok = false;
  std::string reason;
  ImageSegment left, right;
  double left_score = 0, right_score = 0;
  int segments_scored = 0;
  int mirrored_side = -1;  // 0 left, 1 right: that side came from the mirror rule
  // How far each side was moved inward off a shadow's ramp (px, ramp_foot_*; 0: not moved).
  double ramp_shift_px[2] = {0, 0};
  // Not ok because every candidate pair was narrower than min_width_px.
  bool no_wide_pair = false;
  // Not ok because a side's best segment scored under min_score.
  bool faint_side = false;
  // With pairing: the next-best pairs (left, right), best first.
  std::vector<std::pair<ImageSegment, ImageSegment>> alternatives;
};

class EdgeDetector {
 public:
  explicit EdgeDetector(const EdgeSearchOptions& options);
  // `points`: the present shaft points in order, point 1 first (at least two).
  // `edges`: F' (CV_8U, non-zero on edges). `grey`: the frame in grey levels,
  // used by the sub-pixel refinement (may be empty when refinement is off).
  // `min_width_px` (optional): the narrowest the shaft can appear here, at
  // the pair's middle. With points spaced s mm along the axis appearing p px
  // apart, a shaft of radius r appears at least 2r·p/s px wide
  // (foreshortening only shortens p), so the specular stripe's two edges
  // cannot pass for the shaft's.
  EdgeSearchResult Process(const cv::Mat& edges, const std::vector<cv::Point2d>& points, const cv::Mat& grey,
                           double min_width_px = 0.0) const;
  // Distance of a pair's midline from the points' line (px, mean of its two
  // ends; the line the search and MirrorPairs use).
  static double MidlineOffsetPx(const ImageSegment& left, const ImageSegment& right,
                                const std::vector<cv::Point2d>& points);
  // A pair's width (px) at its middle: the mean of its two ends' widths
  // across the points' line (the width Process() holds to min_width_px).
  static double PairWidthPx(const ImageSegment& left, const ImageSegment& right,
                            const std::vector<cv::Point2d>& points);
  // Whether a pair moved after the search (`left`, `right`; from `searched_*`)
  // is no shaft's: its sides cross, its ends' width ratio (wider / narrower,
  // widths across the points' line) grew by more than kMaxTaperGrowth, or it
  // is narrower than `min_width_px` at its middle (0: no floor; Process()'s
  // rule). For the pipeline, after the edge refiner: it corrects each side
  // by a few px, which changes the taper little (the shipped model: at most
  // 1.23x on the four replicate sets and the benchmark, 1.51x on the held-out
  // instruments; on the real in-vivo frames 95 % under 1.33x, 4 of 321 over
  // 1.6x), while a side turned onto other structure changed it 1.67x (blur-
  // trained model) and 2.2x (the model before it).
  static constexpr double kMaxTaperGrowth = 1.6;
  static bool RefinedPairImplausible(const ImageSegment& searched_left, const ImageSegment& searched_right,
                                     const ImageSegment& left, const ImageSegment& right,
                                     const std::vector<cv::Point2d>& points, double min_width_px);
  // For each pair, each side with its mirror image about the points' line
  // as the other side, the mirrored side refined with the mirrored band,
  // in order: candidates for a caller that can tell when a side's edge is
  // missing (evaluation.h, mirror_retry_residual_px).
  std::vector<std::pair<ImageSegment, ImageSegment>> MirrorPairs(
      const std::vector<std::pair<ImageSegment, ImageSegment>>& pairs, const std::vector<cv::Point2d>& points,
      const cv::Mat& grey) const;
  // Moves a side that lies on its own shadow's ramp inward to the ramp's
  // foot, capped where the pair's midline reaches the points' line, and only
  // when that brings the midline toward it (ramp_foot_*); never below
  // `min_width_px`. Sets result->ramp_shift_px. Called by the pipeline after
  // its choice among searches (a side on the wrong edge altogether is the
  // second chance's to fix, not this).
  void ShiftOffShadowRamps(const cv::Mat& grey, const std::vector<cv::Point2d>& points, double min_width_px,
                           EdgeSearchResult* result) const;
  const EdgeSearchOptions& options() const { return o_; }

 private:
  // Where `seg` lies on a shadow's ramp (ramp_foot_*; `other` is the pair's
  // other side): for each point along it every 3 px (those inside the
  // frame), how far inward the ramp's foot lies (px; NaN: no ramp there).
  // Returns how many have a foot.
  int RampFeet(const cv::Mat& grey, const ImageSegment& seg, const ImageSegment& other,
               std::vector<double>* feet_px) const;
  // The sub-pixel refinement of a pair's lines against `grey` (both sides,
  // or `only_side` 0 left / 1 right); `mirrored_side` gets the wider band.
  void Refine(const cv::Mat& grey, ImageSegment* left, ImageSegment* right, int mirrored_side, int only_side = -1) const;
  EdgeSearchOptions o_;
  std::array<float, 256> to_linear_;  // grey level -> linear light ×255 (refine_gamma)
};

// The paper's getIntensity: inverse-distance-weighted mean of F' (scaled to
// 0..1) around X. Public for tests.
double EdgeIntensity(const cv::Mat& edges, const cv::Point2d& x);

}  // namespace lapose
