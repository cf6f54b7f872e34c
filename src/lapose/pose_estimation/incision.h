// The incision point (remote centre of motion) of a box trainer, learned from
// the poses themselves, as a prior for the shaft's direction.
//
// Beyond the paper: every laparoscopic instrument pivots about its trocar, so
// all of one instrument's shaft axes pass (nearly) through one fixed point
// while the scope stays put. The tip is measured well (its position comes
// from the junction and the shaft's width); the axis direction much less well
// (from the two edge lines' slight convergence: 1.7-4° mean on our
// benchmarks). The incision, 150-250 mm up the shaft, turns the accurate tip
// into an accurate direction: tip -> incision.
//
// The estimate is the point that the observed axes point at best: it
// minimises a robust (Cauchy) sum over observations of the angles between
// each axis and the direction from its tip to C, split in two: within the
// plane through the camera centre and the axis (the tilt toward the camera,
// which the edges measure poorly) and across it (seen from the camera: how
// far C's image lies off the shaft's image line, which they measure well),
// the second weighted by IncisionOptions::plane_weight, the first scaled by
// a power of the distance (IncisionOptions::tilt_distance_exponent). The textbook point nearest a set of lines
// (least squares over distances) is biased toward the tips when the
// directions are noisy and spread little (on the unseen-scope test set:
// 40 mm off, against 8 mm for the angular fit) — hence Gauss-Newton here.
//
// Thread-compatible; the tracker keeps one per run, on its pose thread.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <vector>

namespace lapose {

struct IncisionOptions {
  // Angular uncertainty of the prior "the axis points at the incision" (deg)
  // when the pose is fused with it; the estimate's own uncertainty is added
  // in quadrature. It covers a trocar's play. 0 switches the prior off.
  double prior_sigma_deg = 0.5;
  // Observations (poses) the estimate is fitted to: the most recent ones.
  int window_frames = 900;
  // No estimate before this many observations (also the count of newest
  // observations the move test below reads). With the learned edge refiner
  // the early poses are good enough to place it sooner. Measured with the
  // undistorted edge fits (mean orientation, live; replicates = median of
  // the four runs' means): 15: replicates 0.352° (the first 20 frames of
  // each run 0.8-1.6°), benchmark 0.634°, held-out instruments 0.268°,
  // oracle points 0.219°; **8: 0.327° (first 20 frames 0.55-1.0°), 0.637°,
  // 0.280°, 0.201°**; 5: 0.336°; 10: 0.333°. Depth unchanged (replicates
  // 0.451 / 0.452 mm). Measured before, with the first edge refiner, mean
  // orientation error, median of the four replicate runs (live, learned
  // points): 10: 0.63°, **15: 0.54°** (every run equal or better than at
  // 30), 20: 0.61°, 30: 0.62°; benchmark, learned points 15: 0.30°, 30:
  // 0.31°; oracle points 0.255° / 0.268°; held-out instruments 0.40° /
  // 0.49°. Before the edge refiner, 30 was the better choice (an early,
  // poor estimate cost more than it gave: benchmark 15: 1.75°, 30: 1.19°).
  int min_frames = 8;
  // Refit after this many new observations (a refit over 900 poses measured
  // noisy by 2.3° takes about 0.2 ms on this 2-core machine).
  int refit_every_frames = 10;
  // No estimate while the direction it gives at the latest tip is more
  // uncertain than this (deg): the axes have not spread enough yet to place
  // the incision. The prior's σ includes that uncertainty, so a loose early
  // estimate is fused loosely; the frames before it get the edges' own
  // tilt, 4-11° off on average. Learned points, four unseen-scope runs
  // (median of run means): 1°: 2.26 mm depth, 2.43° (one run had no prior
  // on 27 % of its frames, 11° there); 2°: 2.07 mm, 2.23°; 4° and 8°:
  // 1.93 mm, 2.04°. The benchmark (learned or oracle points) got its
  // estimate at min_frames under every setting: no change.
  double max_direction_sigma_deg = 4.0;
  // The incision must lie at least this far up the shaft from the tips (mm).
  double min_distance_mm = 40.0;
  // When the latest min_frames observations point away from the estimate by
  // a median angle above this (deg), the scope or the trocar has moved: the
  // older observations are dropped.
  double reset_angle_deg = 6.0;
  // ... and when those newest observations agree among themselves on a new
  // point to a median angle of at most this (deg); newest poses that agree
  // on no point are a stretch of wrong edge pairs, and the estimate stands.
  double reset_consistency_deg = 3.0;
  // No estimate while the observed axes spread about the fitted point by a
  // median angle above this (deg): they pass through no one point, so
  // there is no fixed pivot to learn (a hand-held scope that moves all the
  // time, an instrument not held in a trocar). Measured with the learned
  // points and the shipped refiners: on every generated test set the spread
  // stays under 2.1° (640×480, the noisiest; 1080p sets under 1°); on the
  // real in-vivo frames (a hand-held scope) the estimate that formed spread
  // 12-37°, and the prior it gave withheld right poses (models/README.md,
  // "The incision on a moving scope"). Equal to reset_angle_deg: newest
  // poses that far off signal a move, and a whole window that far off has
  // no point at all.
  double max_spread_deg = 6.0;
  // Weight of a pose's residual across its interpretation plane (the plane
  // through the camera centre and its axis, fixed by the image line; as an
  // angle seen from the camera) against its residual within the plane (the
  // axis's tilt toward the camera, far noisier): 1 weighs them alike.
  // Learned points, four unseen-scope runs, incision error median of runs
  // 35 mm at 1, 7.6 at 3, 6.0 at 10; the poses did not change beyond the
  // runs' noise (depth 1.93 / 1.97 / 1.97 mm, orientation 2.05 / 2.02 /
  // 2.03°; benchmark 1.51 / 1.49 / 1.49 mm, 1.57 / 1.46 / 1.47°).
  double plane_weight = 10.0;
  // The within-plane residual as angle × (distance tip -> C / 150 mm)^this.
  // 0 fits the tilts as angles: nearly unbiased on zero-mean tilt noise, but
  // the edges-alone tilts lean away from the camera (medians 0.4-1.8° on the
  // four unseen-scope runs: the pair comes out up to 1 px too narrow toward
  // the handle on the shadowed side, docs/geometry-pipeline.md), and every
  // run but one placed the incision too far along the camera's ray
  // (+1.5 to +16 mm). 1 fits distances, biased toward the tips (above). An
  // empirical middle, not a model of that bias: it weighs the far
  // observations' tilts up, and on unbiased tilts errs inward (test:
  // 1° bias 5.6 -> 2.4 mm along the ray; no bias -0.9 -> -3.7 mm).
  // Learned points, four unseen-scope runs (median of run means;
  // benchmark): 0 1.74 mm 2.01°, incision 6.3 mm (1.49 mm 1.47°); 0.3
  // 1.74 mm 1.86° (1.48 mm 1.33°); 0.5 1.75 mm 1.88°, incision 5.9 mm
  // (1.47 mm 1.24°; oracle points 0.459 -> 0.449 mm, 0.61° -> 0.55°); 0.7
  // 1.80 mm 2.33° (1.46 mm 1.14°); 1 1.82 mm 2.51°.
  double tilt_distance_exponent = 0.5;
  void Check() const;
};

class IncisionEstimator {
 public:
  explicit IncisionEstimator(const IncisionOptions& options = {});
  // One measured pose (camera frame); axis unit, tip -> handle. False when
  // it was not taken (not finite, no direction).
  bool Add(const Eigen::Vector3d& tip_in_cam_mm, const Eigen::Vector3d& axis_in_cam);
  void Reset();

  bool has_estimate() const { return has_estimate_; }
  const Eigen::Vector3d& incision_in_cam_mm() const { return incision_in_cam_mm_; }
  // The prior for a tip: unit direction tip -> incision and its uncertainty
  // (deg: prior_sigma_deg and the estimate's own uncertainty there, in
  // quadrature). False when there is no estimate.
  bool DirectionFrom(const Eigen::Vector3d& tip_in_cam_mm, Eigen::Vector3d* axis_in_cam, double* sigma_deg) const;
  // Robust spread of the observed axes about the last fit (deg, median;
  // -1 before any fit); over IncisionOptions::max_spread_deg the fit is no
  // estimate.
  double residual_deg() const { return residual_deg_; }
  // Refits whose spread was over max_spread_deg (no estimate from them).
  int fits_too_spread() const { return fits_too_spread_; }
  int observations() const { return static_cast<int>(obs_.size()); }
  int resets() const { return resets_; }
  // Times the newest observations disagreed with the estimate without
  // agreeing on another point (no reset: IncisionOptions::reset_consistency_deg).
  int disagreements_ignored() const { return disagreements_ignored_; }
  // The estimate alone, without the observations: a copy that reads priors
  // (DirectionFrom) exactly as this one does now, and learns from scratch.
  IncisionEstimator Snapshot() const;

 private:
  struct Observation {
    Eigen::Vector3d tip, axis;
  };
  struct Fit {
    bool ok = false;
    Eigen::Vector3d incision_in_cam_mm = Eigen::Vector3d::Zero();
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
    std::vector<double> angles_deg;  // each observation's axis to the point
  };
  // The robust fit to the observations from index `first` on, starting from
  // `start` (or 200 mm up their mean shaft when null).
  Fit FitPoint(int first, const Eigen::Vector3d* start) const;
  void Refit();

  IncisionOptions o_;
  std::deque<Observation> obs_;
  int since_fit_ = 0;
  int resets_ = 0;
  int disagreements_ignored_ = 0;
  int fits_too_spread_ = 0;
  bool has_estimate_ = false;
  Eigen::Vector3d incision_in_cam_mm_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d covariance_ = Eigen::Matrix3d::Zero();  // of the estimate (mm²)
  double residual_deg_ = -1;
};

// The incision prior for an offline second pass over a recording.
//
// A live run must place the incision from the frames before the current
// one: its first min_frames frames get no prior (4-11° off on average), and
// early frames a loose one. A recording can be read twice. This records a
// causal pass of the estimator and gives each frame the estimate as it stood
// at the end of the frame's stretch, so every frame is fused with the
// estimate from the whole stretch. A stretch ends where the estimator reset
// (the scope or trocar moved); the next one begins with the frames its
// reset kept (the newest min_frames observations), so frames just after a
// move get the new point. Measured, four unseen-scope runs with learned
// points (median of run means): orientation 1.88° -> 0.87°, depth 1.75 ->
// 1.57 mm (models/README.md).
class IncisionSchedule {
 public:
  explicit IncisionSchedule(const IncisionOptions& options = {});
  // The causal pass, in frame order: each frame's pose without the prior
  // (frame ids increasing; frames without a pose are simply not added).
  void Add(int64_t frame_id, const Eigen::Vector3d& tip_in_cam_mm, const Eigen::Vector3d& axis_in_cam);
  // The causal estimator as it stands (the first pass's own prior).
  const IncisionEstimator& causal() const { return estimator_; }
  // Ends the causal pass; For() is valid after it.
  void Finish();
  // What frame_id's prior is read from: its stretch's last estimate; null
  // where that stretch never placed one.
  const IncisionEstimator* For(int64_t frame_id) const;
  int stretches() const { return static_cast<int>(starts_.size()); }
  bool finished() const { return finished_; }
  // First frame of each stretch (the first is the run's start).
  const std::vector<int64_t>& stretch_starts() const { return starts_; }

 private:
  IncisionOptions o_;
  IncisionEstimator estimator_;
  std::deque<int64_t> recent_frames_;  // frame ids of the newest min_frames observations
  std::vector<int64_t> starts_;
  std::vector<IncisionEstimator> estimates_;  // per stretch: its last placed estimate (Snapshot)
  std::vector<bool> placed_;
  IncisionEstimator last_placed_;  // the current stretch's last placed estimate
  bool current_placed_ = false;
  bool finished_ = false;
};

}  // namespace lapose
