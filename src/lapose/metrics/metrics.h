// `lapose metrics`: motion metrics of surgical skill from tooltip
// trajectories (time, path length, depth perception, economy of motion,
// speed, acceleration, smoothness as mean jerk / LDLJ / SPARC, idle time,
// movements, working volume; with two instruments handedness, inter-tool
// distance, bimanual dexterity). Definitions, units and sources:
// docs/metrics.md.
//
// Before differentiating, every trajectory is cut into segments at pose gaps
// longer than max_gap_s, each segment is resampled to a uniform rate and
// low-passed (zero-phase Gaussian, smoothing_cutoff_hz): differentiating raw
// tracked positions three times (jerk) would mostly measure the tracker's
// jitter.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "lapose/util/config.h"

namespace lapose {

struct Trajectory {
  std::string name;  // instrument (file stem, or the `instrument` column)
  std::vector<double> t_s;
  std::vector<Eigen::Vector3d> tip_mm;
  std::vector<Eigen::Vector3d> axis;
  std::vector<char> has_pose;
  std::vector<std::string> status;
  std::vector<int64_t> frame;  // input frame index (to match ground truth)
};

// A pose file of `lapose track` (CSV or JSON Lines); one trajectory per value
// of an `instrument` column, else one named after the file. Throws
// InputError (file, line, what is wrong) on malformed input.
std::vector<Trajectory> LoadPoseFile(const std::string& path);
// A lapose dataset's ground truth, one scope.
Trajectory LoadGroundTruthTrajectory(const std::string& dataset_dir, int camera = 0);

struct MetricsOptions {
  // Consecutive tracked frames farther apart than this split the trajectory;
  // frames without a pose between closer ones are bridged by the resampling.
  double max_gap_s = 0.25;
  double resample_hz = 0.0;           // 0: the input's median frame rate
  // Gaussian low-pass (−3 dB here) before differentiation. 3 Hz keeps hand
  // motion (mostly below 2 Hz in box-trainer tasks) and removes most tracker
  // jitter, which jerk amplifies by (2πf)³.
  double smoothing_cutoff_hz = 3.0;
  double idle_speed_mm_s = 5.0;       // slower = idle
  double movement_speed_mm_s = 10.0;  // a movement: faster than this ...
  double min_movement_s = 0.2;        // ... for at least this long
  double reference_path_mm = 0.0;     // economy of motion reference; 0: straight line first → last position
  double sparc_cutoff_hz = 10.0;      // SPARC defaults of Balasubramanian et al. 2015
  double sparc_amplitude_threshold = 0.05;
  // Spikes: a tracked tip farther than spike_min_mm from the component-wise
  // median of the tracked tips around it (as many either side as
  // spike_half_window_s holds at the median frame rate, at least one), and
  // than 3 scaled MADs of their distances to it (the window's own motion and
  // jitter raise the threshold: 13 mm at 30 mm/s and 30 fps), is not used (a
  // gap, bridged as above; counted as spike_frames). Why: a wholly wrong edge
  // pair puts one pose 15-50 mm off along its camera ray (models/README.md,
  // "Three more unseen scopes"); one such frame adds twice that to the path
  // and dominates jerk, and a hand does not jump 10 mm and back within a
  // tenth of a second. A median follows steady motion and steps, so neither
  // is taken for a spike; runs of wrong frames longer than the half-window
  // are not caught, and a reversal sharp enough to leave its neighbours'
  // median by 10 mm is taken for one (at 10 fps a 1.5 Hz swing of 40 mm
  // amplitude; at 30 fps twice as fast). 0: off.
  double spike_min_mm = 10.0;
  double spike_half_window_s = 0.1;
  void Check() const;
};

// Which tracked frames of `t` are spikes (MetricsOptions::spike_min_mm);
// false everywhere when that is 0.
std::vector<char> SpikeFrames(const Trajectory& t, const MetricsOptions& o);

// A uniformly resampled, smoothed piece of trajectory with its derivatives.
struct Segment {
  double t0_s = 0, dt_s = 0;
  std::vector<Eigen::Vector3d> p, v, a, j, axis;
  double duration_s() const { return p.empty() ? 0 : (p.size() - 1) * dt_s; }
};
// `spike_frames` (may be null): how many tracked frames were left out as spikes.
std::vector<Segment> Segments(const Trajectory& t, const MetricsOptions& o, int* spike_frames = nullptr);

// Metrics of one instrument (snake_case keys with units).
Json ComputeMetrics(const Trajectory& t, const MetricsOptions& o);
// Two instruments over their common time.
Json ComputeBimanualMetrics(const Trajectory& a, const Trajectory& b, const MetricsOptions& o);

// Smoothness of one speed profile (samples at `dt_s`).
double LogDimensionlessJerk(const Segment& s);
double Sparc(const std::vector<double>& speed, double dt_s, double cutoff_hz, double amplitude_threshold);

struct Session {
  std::string label;  // e.g. the file name, or "trainee" / "expert"
  std::vector<Trajectory> instruments;
  Json metrics;        // as written to metrics.json
  Trajectory ground_truth;  // empty when none
};

// Fills session->metrics: each instrument's ComputeMetrics (an "error" key
// where its trajectory has too little motion) and, with two instruments,
// "bimanual". Returns how many instruments have metrics.
int ComputeSessionMetrics(Session* session, const MetricsOptions& o);

// metrics.json / metrics.csv content and the self-contained HTML report.
Json SessionsToJson(const std::vector<Session>& sessions, const MetricsOptions& o);
std::string SessionsToCsv(const std::vector<Session>& sessions);
std::string RenderReport(const std::vector<Session>& sessions, const MetricsOptions& o);
// All three into `dir` (created): metrics.json, metrics.csv, report.html.
void WriteSessionReport(const std::vector<Session>& sessions, const MetricsOptions& o, const std::string& dir);

}  // namespace lapose
