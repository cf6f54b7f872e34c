#include "lapose/pose_estimation/incision.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

#include <cmath>

#include "lapose/util/error.h"
#include "lapose/util/random.h"

namespace lapose {
namespace {

constexpr double kDeg = M_PI / 180.0;

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) / kDeg;
}

// An axis pointing from `tip` at `incision`, turned by a random angle of
// standard deviation `noise_deg` per component (as a measured axis is).
Eigen::Vector3d NoisyAxis(const Eigen::Vector3d& tip, const Eigen::Vector3d& incision, double noise_deg, Rng* rng) {
  const Eigen::Vector3d u = (incision - tip).normalized();
  const Eigen::Vector3d e1 = u.unitOrthogonal(), e2 = u.cross(e1);
  return (u + noise_deg * kDeg * (rng->Normal() * e1 + rng->Normal() * e2)).normalized();
}

// A box trainer's geometry: tips in a 60 mm cube 100 mm in front of the
// scope, the incision 200 mm up the shafts.
Eigen::Vector3d RandomTip(Rng* rng) {
  return {rng->Uniform(-30, 30), rng->Uniform(-30, 30), rng->Uniform(70, 130)};
}

TEST(Incision, RecoversTheIncisionFromNoisyAxesAndGivesASharperDirection) {
  const Eigen::Vector3d incision(90, -150, 15);
  Rng rng(11);
  IncisionEstimator est;
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> tests;
  for (int i = 0; i < 400; ++i) {
    const Eigen::Vector3d tip = RandomTip(&rng);
    Eigen::Vector3d axis = NoisyAxis(tip, incision, 2.0, &rng);
    if (i % 10 == 3) axis = NoisyAxis(tip, incision + Eigen::Vector3d(80, 60, 0), 1.0, &rng);  // 10 % wrong edge pairs
    est.Add(tip, axis);
  }
  ASSERT_TRUE(est.has_estimate());
  const double err_mm = (est.incision_in_cam_mm() - incision).norm();
  RecordProperty("incision_error_mm", std::to_string(err_mm));
  EXPECT_LT(err_mm, 3.0);
  // The axis measured at 2° per component (2.5° mean) against tip -> incision.
  double measured = 0, prior = 0;
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d tip = RandomTip(&rng), truth = (incision - tip).normalized();
    Eigen::Vector3d dir;
    double sigma_deg = 0;
    ASSERT_TRUE(est.DirectionFrom(tip, &dir, &sigma_deg));
    EXPECT_GT(sigma_deg, 0.5 - 1e-9);  // never sharper than the configured trocar play
    measured += AngleDeg(NoisyAxis(tip, incision, 2.0, &rng), truth) / 200;
    prior += AngleDeg(dir, truth) / 200;
  }
  RecordProperty("measured_axis_error_deg", std::to_string(measured));
  RecordProperty("prior_direction_error_deg", std::to_string(prior));
  EXPECT_GT(measured, 2.0);
  EXPECT_LT(prior, 0.4);
}

TEST(Incision, TheLineDistanceSolutionWouldBeBiasedTowardTheTips) {
  // Why the estimator fits angles: with noisy, little-spread axes the point
  // nearest all lines (least squares over distances) moves toward the tips.
  const Eigen::Vector3d incision(90, -150, 15);
  Rng rng(5);
  IncisionEstimator est;
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d tip = RandomTip(&rng), axis = NoisyAxis(tip, incision, 3.0, &rng);
    est.Add(tip, axis);
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - axis * axis.transpose();
    M += P;
    b += P * tip;
  }
  const Eigen::Vector3d nearest = M.ldlt().solve(b);
  ASSERT_TRUE(est.has_estimate());
  const double ours = (est.incision_in_cam_mm() - incision).norm(), naive = (nearest - incision).norm();
  RecordProperty("angular_fit_error_mm", std::to_string(ours));
  RecordProperty("line_distance_fit_error_mm", std::to_string(naive));
  EXPECT_LT(ours, 5.0);
  EXPECT_GT(naive, 20.0);  // measured: 55 mm against 1.5
}

TEST(Incision, NoEstimateBeforeEnoughSpreadAndAfterAMoveItRelearns) {
  IncisionOptions o;
  IncisionEstimator est(o);
  const Eigen::Vector3d first(90, -150, 15), second(-120, -100, 40);
  Rng rng(3);
  // Too few observations: nothing to say.
  for (int i = 0; i < o.min_frames - 1; ++i) {
    const Eigen::Vector3d tip = RandomTip(&rng);
    est.Add(tip, NoisyAxis(tip, first, 1.0, &rng));
  }
  EXPECT_FALSE(est.has_estimate());
  Eigen::Vector3d dir;
  double sigma = 0;
  EXPECT_FALSE(est.DirectionFrom({0, 0, 100}, &dir, &sigma));
  // One tip position only (all lines through one point): the incision is
  // anywhere along them, so no direction either... except the trivial one,
  // which DirectionFrom refuses by its uncertainty.
  IncisionEstimator still(o);
  for (int i = 0; i < 100; ++i) still.Add({0, 0, 100}, NoisyAxis({0, 0, 100}, first, 1.0, &rng));
  EXPECT_FALSE(still.has_estimate() && still.DirectionFrom({20, 0, 100}, &dir, &sigma));
  // Learn the first incision, then the trocar moves: the estimator resets
  // and learns the second.
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d tip = RandomTip(&rng);
    est.Add(tip, NoisyAxis(tip, first, 1.0, &rng));
  }
  ASSERT_TRUE(est.has_estimate());
  EXPECT_LT((est.incision_in_cam_mm() - first).norm(), 5.0);
  EXPECT_EQ(est.resets(), 0);
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d tip = RandomTip(&rng);
    est.Add(tip, NoisyAxis(tip, second, 1.0, &rng));
  }
  EXPECT_GE(est.resets(), 1);
  ASSERT_TRUE(est.has_estimate());
  EXPECT_LT((est.incision_in_cam_mm() - second).norm(), 5.0);
}

TEST(Incision, AStretchOfWrongAxesIsNotAMove) {
  // Wrong edge pairs come in stretches (a background that fools the edge
  // search for a whole sequence): the newest axes then disagree with the
  // estimate, but on no common point. The estimate must stand.
  const Eigen::Vector3d incision(90, -150, 15);
  Rng rng(21);
  IncisionEstimator est;
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d tip = RandomTip(&rng);
    est.Add(tip, NoisyAxis(tip, incision, 1.5, &rng));
  }
  ASSERT_TRUE(est.has_estimate());
  for (int i = 0; i < 60; ++i) {
    const Eigen::Vector3d tip = RandomTip(&rng);
    est.Add(tip, NoisyAxis(tip, incision, 15.0, &rng));  // 15° per component: a median of about 18° off
  }
  EXPECT_EQ(est.resets(), 0);
  EXPECT_GE(est.disagreements_ignored(), 1);  // the stretch was seen and judged
  ASSERT_TRUE(est.has_estimate());
  const double err_mm = (est.incision_in_cam_mm() - incision).norm();
  RecordProperty("incision_error_after_stretch_mm", std::to_string(err_mm));
  EXPECT_LT(err_mm, 8.0);
}

TEST(Incision, AxesThroughNoOnePointGiveNoEstimate) {
  // A scope that moves all the time (hand-held, as on the real in-vivo
  // frames): the point the shaft pivots about moves in the camera's frame,
  // here by up to 40 mm each way (about 11° seen from the tips),
  // from one pose to the next, so the axes pass through no one point. Any
  // point fitted to them would be a prior that holds nowhere.
  const Eigen::Vector3d centre(90, -150, 15);
  Rng rng(31);
  IncisionEstimator moving, fixed;
  IncisionOptions lax;
  lax.max_spread_deg = 90;
  IncisionEstimator moving_lax(lax);
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d tip = RandomTip(&rng);
    const Eigen::Vector3d shaken =
        centre + Eigen::Vector3d(rng.Uniform(-40, 40), rng.Uniform(-40, 40), rng.Uniform(-40, 40));
    const Eigen::Vector3d axis = NoisyAxis(tip, shaken, 1.0, &rng);
    moving.Add(tip, axis);
    moving_lax.Add(tip, axis);
    fixed.Add(tip, NoisyAxis(tip, centre, 2.0, &rng));
  }
  RecordProperty("moving_spread_deg", std::to_string(moving.residual_deg()));
  RecordProperty("fixed_spread_deg", std::to_string(fixed.residual_deg()));
  EXPECT_FALSE(moving.has_estimate());
  EXPECT_GE(moving.fits_too_spread(), 25);  // every refit once the warm-up is over
  EXPECT_GT(moving.residual_deg(), IncisionOptions().max_spread_deg);
  Eigen::Vector3d dir;
  double sigma = 0;
  EXPECT_FALSE(moving.DirectionFrom({0, 0, 100}, &dir, &sigma));
  // The same axes with the gate wide open: a point is fitted (the gate, not
  // the fit, refused it).
  EXPECT_TRUE(moving_lax.has_estimate());
  EXPECT_EQ(moving_lax.fits_too_spread(), 0);
  // A fixed pivot with 2° noise per component stays well inside the gate.
  ASSERT_TRUE(fixed.has_estimate());
  EXPECT_EQ(fixed.fits_too_spread(), 0);
  EXPECT_LT(fixed.residual_deg(), 3.5);
}

TEST(Incision, WeighingTheImageLineAboveTheTiltPlacesItBetter) {
  // Axes as the edges measure them: their image line to a fifth of a degree
  // (across the plane through the camera centre and the axis), their tilt
  // toward the camera to 5° (within that plane).
  const Eigen::Vector3d incision(90, -150, 15);
  double err_mm[2] = {0, 0};
  const double weights[2] = {1.0, 10.0};
  for (int k = 0; k < 2; ++k) {
    IncisionOptions o;
    o.plane_weight = weights[k];
    o.tilt_distance_exponent = 0;  // unbiased tilts: angles (see the exponent's own test)
    IncisionEstimator est(o);
    Rng rng(23);
    for (int i = 0; i < 300; ++i) {
      const Eigen::Vector3d tip = RandomTip(&rng), u = (incision - tip).normalized();
      const Eigen::Vector3d across = tip.cross(u).normalized(), within = across.cross(u);
      est.Add(tip, (u + kDeg * (0.2 * rng.Normal() * across + 5.0 * rng.Normal() * within)).normalized());
    }
    ASSERT_TRUE(est.has_estimate());
    err_mm[k] = (est.incision_in_cam_mm() - incision).norm();
  }
  RecordProperty("incision_error_weight_1_mm", std::to_string(err_mm[0]));
  RecordProperty("incision_error_weight_10_mm", std::to_string(err_mm[1]));
  EXPECT_LT(err_mm[1], 0.6 * err_mm[0]);
  EXPECT_LT(err_mm[1], 5.0);
}

// Where along the camera's ray through the incision a fit places it (mm, +:
// too far), mean of eight runs of 300 axes: image lines noisy by 0.2°,
// tilts by 5° and biased by `tilt_bias_deg` away from the camera.
double AlongRayErrorMm(double tilt_distance_exponent, double tilt_bias_deg) {
  const Eigen::Vector3d incision(90, -150, 15);
  IncisionOptions o;
  o.tilt_distance_exponent = tilt_distance_exponent;
  double along_mm = 0;
  constexpr int kRuns = 8;
  for (int run = 0; run < kRuns; ++run) {
    IncisionEstimator est(o);
    Rng rng(100 + run);
    for (int i = 0; i < 300; ++i) {
      const Eigen::Vector3d tip = RandomTip(&rng), u = (incision - tip).normalized();
      const Eigen::Vector3d across = tip.cross(u).normalized();
      Eigen::Vector3d away = across.cross(u);  // within the plane, away from the camera
      if (away.dot(tip) < 0) away = -away;
      const double tilt_deg = tilt_bias_deg + 5.0 * rng.Normal();
      est.Add(tip, (u + kDeg * (0.2 * rng.Normal() * across + tilt_deg * away)).normalized());
    }
    EXPECT_TRUE(est.has_estimate());
    along_mm += (est.incision_in_cam_mm() - incision).dot(incision.normalized()) / kRuns;
  }
  return along_mm;
}

TEST(Incision, TheDistanceExponentOffsetsTiltsBiasedAwayFromTheCamera) {
  // The edges' pair comes out slightly too narrow toward the handle on a
  // shadowed side (docs/geometry-pipeline.md), so the edges-alone tilts lean
  // away from the camera: medians 0.4-1.8° on the four unseen-scope runs,
  // and every fit by angles placed the incision too far along the ray. A 1°
  // bias here: angles alone put it ~7 mm too far, the default exponent less
  // than half that. On unbiased tilts the exponent errs inward instead (its
  // cost, held to a few mm here).
  const double exponent = IncisionOptions().tilt_distance_exponent;
  const double biased_angles = AlongRayErrorMm(0.0, 1.0), biased_default = AlongRayErrorMm(exponent, 1.0);
  const double unbiased_angles = AlongRayErrorMm(0.0, 0.0), unbiased_default = AlongRayErrorMm(exponent, 0.0);
  RecordProperty("biased_angles_mm", std::to_string(biased_angles));
  RecordProperty("biased_default_mm", std::to_string(biased_default));
  RecordProperty("unbiased_angles_mm", std::to_string(unbiased_angles));
  RecordProperty("unbiased_default_mm", std::to_string(unbiased_default));
  EXPECT_GT(biased_angles, 4.0);
  EXPECT_LT(std::abs(biased_default), 0.6 * biased_angles);
  EXPECT_LT(std::abs(unbiased_angles), 2.0);
  EXPECT_LT(std::abs(unbiased_default), 4.0);
}

// The offline schedule: every frame of a stretch, its first ones too, reads
// the estimate from the end of the stretch; after a move the frames from
// the first one the reset kept read the second point, the frames before it
// the first.
TEST(IncisionSchedule, EachFrameReadsTheEstimateOfItsWholeStretch) {
  IncisionOptions o;
  const Eigen::Vector3d first(90, -150, 15), second(-120, -100, 40);
  Rng rng(5);
  IncisionSchedule schedule(o);
  std::vector<int64_t> placed_causally;
  int64_t frame = 0;
  // Frame ids with gaps (frames without a pose are not added).
  for (int i = 0; i < 300; ++i, frame += 1 + (i % 7 == 0)) {
    const Eigen::Vector3d tip = RandomTip(&rng);
    schedule.Add(frame, tip, NoisyAxis(tip, first, 1.5, &rng));
    if (schedule.causal().has_estimate()) placed_causally.push_back(frame);
  }
  const int64_t move = frame;
  for (int i = 0; i < 300; ++i, ++frame) {
    const Eigen::Vector3d tip = RandomTip(&rng);
    schedule.Add(frame, tip, NoisyAxis(tip, second, 1.5, &rng));
  }
  EXPECT_THROW(schedule.For(0), std::logic_error);
  schedule.Finish();
  EXPECT_THROW(schedule.Add(frame, RandomTip(&rng), {0, 0, 1}), std::logic_error);
  ASSERT_EQ(schedule.stretches(), 2);
  ASSERT_FALSE(placed_causally.empty());
  EXPECT_GE(placed_causally.front(), o.min_frames - 1);  // causally nothing before the warm-up
  // The second stretch starts at the move or a little after it (the reset
  // needs the newest min_frames observations to disagree), not before.
  const int64_t start = schedule.stretch_starts()[1];
  EXPECT_GE(start, move);
  EXPECT_LE(start, move + 3 * o.min_frames);
  const IncisionEstimator* a = schedule.For(0);  // the run's first frame: before any causal estimate
  const IncisionEstimator* b = schedule.For(start - 1);
  const IncisionEstimator* c = schedule.For(start);
  const IncisionEstimator* d = schedule.For(frame + 1000);
  ASSERT_TRUE(a && b && c && d);
  EXPECT_EQ(a, b);
  EXPECT_EQ(c, d);
  EXPECT_LT((a->incision_in_cam_mm() - first).norm(), 5.0);
  EXPECT_LT((c->incision_in_cam_mm() - second).norm(), 5.0);
  // The first frame's prior is as sharp as the stretch's end, not absent.
  Eigen::Vector3d dir;
  double sigma_deg = 0;
  const Eigen::Vector3d tip(0, 0, 100);
  ASSERT_TRUE(a->DirectionFrom(tip, &dir, &sigma_deg));
  EXPECT_LT(AngleDeg(dir, first - tip), 1.0);
  EXPECT_LT(sigma_deg, 1.0);
  // A run too short to place the incision gives no prior anywhere.
  IncisionSchedule short_run(o);
  for (int i = 0; i < o.min_frames - 1; ++i) {
    const Eigen::Vector3d t = RandomTip(&rng);
    short_run.Add(i, t, NoisyAxis(t, first, 1.5, &rng));
  }
  short_run.Finish();
  EXPECT_EQ(short_run.For(0), nullptr);
}

TEST(Incision, OptionsCheckNamesTheBadValue) {
  IncisionOptions o;
  o.prior_sigma_deg = -1;
  try {
    o.Check();
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("prior_sigma_deg"), std::string::npos);
  }
  o = IncisionOptions();
  o.window_frames = o.min_frames - 1;  // a window that can never hold the warm-up
  EXPECT_THROW(o.Check(), InputError);
  o = IncisionOptions();
  o.tilt_distance_exponent = 1.5;
  EXPECT_THROW(o.Check(), InputError);
  o = IncisionOptions();
  o.max_spread_deg = 0;
  EXPECT_THROW(o.Check(), InputError);
}

}  // namespace
}  // namespace lapose
