#include "lapose/pose_estimation/incision.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "lapose/util/error.h"

namespace lapose {
namespace {
constexpr double kDeg = M_PI / 180.0;

double MedianOf(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}
}  // namespace

void IncisionOptions::Check() const {
  if (!(prior_sigma_deg >= 0 && prior_sigma_deg <= 45))
    throw InputError("incision.prior_sigma_deg must be in [0, 45] (deg; 0: no incision prior)");
  if (min_frames < 5) throw InputError("incision.min_frames must be >= 5");
  if (window_frames < min_frames) throw InputError("incision.window_frames must be >= incision.min_frames");
  if (refit_every_frames < 1) throw InputError("incision.refit_every_frames must be >= 1");
  if (!(max_direction_sigma_deg > 0)) throw InputError("incision.max_direction_sigma_deg must be > 0 (deg)");
  if (!(min_distance_mm >= 0)) throw InputError("incision.min_distance_mm must be >= 0 (mm)");
  if (!(reset_angle_deg > 0)) throw InputError("incision.reset_angle_deg must be > 0 (deg)");
  if (!(reset_consistency_deg > 0)) throw InputError("incision.reset_consistency_deg must be > 0 (deg)");
  if (!(max_spread_deg > 0)) throw InputError("incision.max_spread_deg must be > 0 (deg)");
  if (!(plane_weight > 0)) throw InputError("incision.plane_weight must be > 0 (1: every direction alike)");
  if (!(tilt_distance_exponent >= 0 && tilt_distance_exponent <= 1))
    throw InputError("incision.tilt_distance_exponent must be in [0, 1] (0: angles, 1: distances)");
}

IncisionEstimator::IncisionEstimator(const IncisionOptions& options) : o_(options) { o_.Check(); }

void IncisionEstimator::Reset() {
  obs_.clear();
  since_fit_ = 0;
  has_estimate_ = false;
  residual_deg_ = -1;
}

bool IncisionEstimator::Add(const Eigen::Vector3d& tip, const Eigen::Vector3d& axis) {
  if (!tip.allFinite() || !axis.allFinite() || axis.norm() < 0.5) return false;
  obs_.push_back({tip, axis.normalized()});
  while (static_cast<int>(obs_.size()) > o_.window_frames) obs_.pop_front();
  if (++since_fit_ >= o_.refit_every_frames || (!has_estimate_ && static_cast<int>(obs_.size()) == o_.min_frames)) {
    since_fit_ = 0;
    Refit();
  }
  return true;
}

IncisionEstimator IncisionEstimator::Snapshot() const {
  IncisionEstimator s(o_);
  s.has_estimate_ = has_estimate_;
  s.incision_in_cam_mm_ = incision_in_cam_mm_;
  s.covariance_ = covariance_;
  s.residual_deg_ = residual_deg_;
  s.resets_ = resets_;
  s.disagreements_ignored_ = disagreements_ignored_;
  s.fits_too_spread_ = fits_too_spread_;
  return s;
}

IncisionEstimator::Fit IncisionEstimator::FitPoint(int first, const Eigen::Vector3d* start) const {
  const int n = static_cast<int>(obs_.size()) - first;
  Fit f;
  // Start from the last estimate, or 200 mm up the mean shaft (a box
  // trainer's tip-to-incision distance is 150-250 mm); the fit converges
  // from either (measured: from the biased line-distance solution, from
  // twice it and from the truth, to the same point).
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  if (start) {
    c = *start;
  } else {
    Eigen::Vector3d mean_tip = Eigen::Vector3d::Zero(), mean_axis = Eigen::Vector3d::Zero();
    for (int i = first; i < first + n; ++i) mean_tip += obs_[i].tip, mean_axis += obs_[i].axis;
    c = mean_tip / n + 200.0 * mean_axis.normalized();
  }
  // Each observation's residual in two parts. Across its interpretation
  // plane (the plane through the camera centre and the shaft's axis, normal
  // n = tip × axis; fixed by the shaft's image line, measured to a tenth of
  // a degree): the angle, seen from the camera, between the point and the
  // plane, n · unit(C), i.e. how far the point's image lies off the shaft's
  // image line. Seen from the camera rather than from the tip, it does not
  // change along the ray through C and so says nothing about C's depth
  // (measured from the tip it shrinks toward the camera centre, which lies on
  // every plane, and a heavy weight on it pulled the fit there). Within the
  // plane (the tilt toward the camera, from the edges' convergence: degrees
  // off): the angle between the axis and tip -> C. The across part is
  // weighted by o_.plane_weight, so the noisy tilts place the incision only
  // along the ray that the planes share. The within part is scaled by
  // (|C - tip| / kTiltReferenceMm)^tilt_distance_exponent, which weighs the
  // far observations' tilts up: the measured tilts lean away from the camera
  // (the edge pair a little too narrow toward the handle on a shadowed
  // side), which places C too far along that ray when the tilts count as
  // angles alone (six of seven runs: +1.5 to +16 mm along it, < 1.1 mm
  // across); on unbiased tilts the exponent errs inward instead
  // (IncisionOptions::tilt_distance_exponent, tests).
  std::vector<Eigen::Matrix3d> basis(n);
  for (int i = 0; i < n; ++i) {
    const Observation& ob = obs_[first + i];
    Eigen::Vector3d normal = ob.tip.cross(ob.axis);
    if (normal.norm() < 1e-9 * ob.tip.norm()) normal = ob.axis.unitOrthogonal();  // axis along the ray
    normal.normalize();
    basis[i].row(0) = normal.transpose();
    basis[i].row(1) = normal.cross(ob.axis).normalized().transpose();
    basis[i].row(2) = ob.axis.transpose();  // along the axis: keeps a point behind the tip from fitting
  }
  std::vector<Eigen::Vector3d> res(n);
  std::vector<double> norms(n), weights(n), tilt_scale(n, 1.0);
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  constexpr double kTiltReferenceMm = 150;  // keeps the within part's scale near an angle's
  const double p = o_.tilt_distance_exponent;
  auto residuals = [&](const Eigen::Vector3d& at) {
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d d = at - obs_[first + i].tip;
      res[i] = basis[i] * (d.normalized() - obs_[first + i].axis);
      res[i][0] = o_.plane_weight * basis[i].row(0).dot(at.normalized());
      if (p > 0) res[i].tail<2>() *= (tilt_scale[i] = std::pow(d.norm() / kTiltReferenceMm, p));
      norms[i] = res[i].norm();
    }
  };
  bool ok = true;
  for (int it = 0; it < 40; ++it) {
    residuals(c);
    // Cauchy weights on a robust scale (floored at 0.2°): a wrong edge pair
    // gives an axis tens of degrees off, and must not drag the point. One
    // scale per part, so that an observation's weight does not depend on
    // plane_weight (one scale for both would be set by the weighted across
    // part, and every tilt would count as an outlier).
    std::vector<double> across(n), within(n);
    for (int i = 0; i < n; ++i) across[i] = std::abs(res[i][0]), within[i] = res[i].tail<2>().norm();
    const double scale_across = std::max(1.4826 * MedianOf(across), 0.2 * kDeg * o_.plane_weight);
    const double scale_within = std::max(1.4826 * MedianOf(within), 0.2 * kDeg);
    H.setZero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    // d unit(C) / dC: the across part's derivative, the same for every pose.
    const Eigen::Vector3d c_unit = c.normalized();
    const Eigen::Matrix3d d_c_unit = (Eigen::Matrix3d::Identity() - c_unit * c_unit.transpose()) / c.norm();
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d d = c - obs_[first + i].tip;
      const double len = d.norm();
      if (len < 1e-6) continue;
      const Eigen::Vector3d u = d / len;
      Eigen::Matrix3d J = basis[i] * (Eigen::Matrix3d::Identity() - u * u.transpose()) / len;
      J.row(0) = o_.plane_weight * basis[i].row(0) * d_c_unit;
      if (p > 0) {
        // d(s·r)/dC = s·dr/dC + r·(p·s/|d|)·u^T, s = (|d| / ref)^p; s·r is res.
        J.bottomRows<2>() = tilt_scale[i] * J.bottomRows<2>() + res[i].tail<2>() * (p / len) * u.transpose();
      }
      const double za = res[i][0] / (2.385 * scale_across), zw = res[i].tail<2>().norm() / (2.385 * scale_within);
      weights[i] = 1.0 / (1.0 + za * za + zw * zw);
      H += weights[i] * J.transpose() * J;
      g += weights[i] * J.transpose() * res[i];
    }
    Eigen::Vector3d step = H.ldlt().solve(-g);
    if (!step.allFinite()) {
      ok = false;
      break;
    }
    if (step.norm() > 100.0) step *= 100.0 / step.norm();  // nearly parallel axes: a flat valley
    c += step;
    if (step.norm() < 1e-3) break;
  }
  residuals(c);
  // Valid only up the shafts (not behind the tips) and well conditioned.
  std::vector<double> along(n);
  f.angles_deg.resize(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d u = (c - obs_[first + i].tip).normalized();
    along[i] = (c - obs_[first + i].tip).dot(obs_[first + i].axis);
    f.angles_deg[i] = std::acos(std::clamp(u.dot(obs_[first + i].axis), -1.0, 1.0)) / kDeg;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(H);
  f.ok = ok && c.allFinite() && MedianOf(along) >= o_.min_distance_mm && eig.eigenvalues().minCoeff() > 0;
  if (!f.ok) return f;
  // Covariance of the estimate: per-component residual variance (weighted;
  // each residual has two free components) times H⁻¹.
  double sw = 0, swr = 0;
  for (int i = 0; i < n; ++i) sw += weights[i], swr += weights[i] * norms[i] * norms[i];
  f.covariance = (swr / (2.0 * sw)) * H.inverse();
  f.incision_in_cam_mm = c;
  return f;
}

void IncisionEstimator::Refit() {
  const int n = static_cast<int>(obs_.size());
  if (n < o_.min_frames) {
    has_estimate_ = false;
    return;
  }
  Fit f = FitPoint(0, has_estimate_ ? &incision_in_cam_mm_ : nullptr);
  if (!f.ok) {
    has_estimate_ = false;
    return;
  }
  // Moved scope or trocar: the newest observations disagree with the fit,
  // and agree among themselves on another point. Newest poses that agree on
  // no point are wrong edge pairs (a stretch of frames on a background that
  // fools the edge search), not a move: the old estimate stands, and their
  // weights in the fit stay low. (Measured: resetting on disagreement alone
  // rebuilt the estimate from such a stretch, 37-53 mm off on two of four
  // unseen-scope replicates; models/README.md.)
  if (n > 2 * o_.min_frames) {
    const std::vector<double> recent(f.angles_deg.end() - o_.min_frames, f.angles_deg.end());
    if (MedianOf(recent) > o_.reset_angle_deg) {
      const Fit moved = FitPoint(n - o_.min_frames, nullptr);
      if (moved.ok && MedianOf(moved.angles_deg) <= o_.reset_consistency_deg) {
        obs_.erase(obs_.begin(), obs_.end() - o_.min_frames);
        ++resets_;
        f = moved;
      } else {
        ++disagreements_ignored_;
      }
    }
  }
  residual_deg_ = MedianOf(f.angles_deg);
  if (residual_deg_ > o_.max_spread_deg) {
    // The axes share no point (IncisionOptions::max_spread_deg): no prior
    // until they do. The next fit starts afresh, not from this point.
    ++fits_too_spread_;
    has_estimate_ = false;
    return;
  }
  covariance_ = f.covariance;
  incision_in_cam_mm_ = f.incision_in_cam_mm;
  has_estimate_ = true;
}

bool IncisionEstimator::DirectionFrom(const Eigen::Vector3d& tip, Eigen::Vector3d* axis, double* sigma_deg) const {
  if (!has_estimate_) return false;
  const Eigen::Vector3d d = incision_in_cam_mm_ - tip;
  const double len = d.norm();
  if (!(len >= std::max(o_.min_distance_mm, 1e-6))) return false;
  const Eigen::Vector3d u = d / len;
  const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - u * u.transpose();
  // Per-component angular uncertainty of u from the estimate's covariance.
  const double own_deg = std::sqrt(std::max(0.0, (P * covariance_ * P).trace() / 2.0)) / len / kDeg;
  if (own_deg > o_.max_direction_sigma_deg) return false;
  *axis = u;
  *sigma_deg = std::hypot(o_.prior_sigma_deg, own_deg);
  return true;
}

IncisionSchedule::IncisionSchedule(const IncisionOptions& options)
    : o_(options), estimator_(options), starts_{std::numeric_limits<int64_t>::min()}, last_placed_(options) {}

void IncisionSchedule::Add(int64_t frame_id, const Eigen::Vector3d& tip, const Eigen::Vector3d& axis) {
  if (finished_) throw std::logic_error("IncisionSchedule::Add after Finish");
  const int resets_before = estimator_.resets();
  if (!estimator_.Add(tip, axis)) return;
  recent_frames_.push_back(frame_id);
  while (static_cast<int>(recent_frames_.size()) > o_.min_frames) recent_frames_.pop_front();
  if (estimator_.resets() != resets_before) {
    // The observations this frame's refit kept open the next stretch; the
    // one before ends with its last estimate from before the move.
    estimates_.push_back(last_placed_);
    placed_.push_back(current_placed_);
    starts_.push_back(recent_frames_.front());
    current_placed_ = false;
  }
  if (estimator_.has_estimate()) {
    last_placed_ = estimator_.Snapshot();
    current_placed_ = true;
  }
}

void IncisionSchedule::Finish() {
  if (finished_) return;
  estimates_.push_back(last_placed_);
  placed_.push_back(current_placed_);
  finished_ = true;
}

const IncisionEstimator* IncisionSchedule::For(int64_t frame_id) const {
  if (!finished_) throw std::logic_error("IncisionSchedule::For before Finish");
  // The last stretch that starts at or before frame_id (the first starts at
  // the lowest id there is).
  const size_t k = static_cast<size_t>(std::upper_bound(starts_.begin(), starts_.end(), frame_id) - starts_.begin()) - 1;
  return placed_[k] ? &estimates_[k] : nullptr;
}

}  // namespace lapose
