#include "lapose/metrics/metrics.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numeric>
#include <opencv2/core.hpp>
#include <sstream>

extern "C" {
#include <libqhull_r/qhull_ra.h>
}

#include "lapose/dataset/dataset.h"
#include "lapose/util/csv.h"
#include "lapose/util/error.h"
#include "lapose/util/stats.h"

namespace lapose {
namespace fs = std::filesystem;

void MetricsOptions::Check() const {
  if (!(max_gap_s > 0)) throw InputError("--max-gap-s must be > 0");
  if (!(resample_hz >= 0)) throw InputError("--resample-hz must be >= 0");
  if (!(smoothing_cutoff_hz > 0)) throw InputError("--smoothing-cutoff-hz must be > 0");
  if (!(idle_speed_mm_s >= 0 && movement_speed_mm_s > 0 && min_movement_s >= 0))
    throw InputError("idle/movement thresholds must be >= 0 (movement speed > 0)");
  if (!(reference_path_mm >= 0)) throw InputError("--reference-path-mm must be >= 0");
  if (!(sparc_cutoff_hz > 0 && sparc_amplitude_threshold > 0 && sparc_amplitude_threshold < 1))
    throw InputError("SPARC: need cutoff > 0 and 0 < amplitude threshold < 1");
  if (!(spike_min_mm >= 0)) throw InputError("--spike-min-mm must be >= 0 (mm; 0: off)");
  if (!(spike_half_window_s > 0 && spike_half_window_s <= 2))
    throw InputError("--spike-half-window-s must be in (0, 2] (s either side)");
}

namespace {

double ParseNumber(const std::string& s, const std::string& where) {
  try {
    size_t n = 0;
    const double v = std::stod(s, &n);
    if (n != s.size() || !std::isfinite(v)) throw std::invalid_argument(s);
    return v;
  } catch (const std::exception&) {
    throw InputError(where + ": '" + s + "' is not a number");
  }
}

void CheckTimes(const Trajectory& t, const std::string& path) {
  for (size_t i = 1; i < t.t_s.size(); ++i)
    if (!(t.t_s[i] > t.t_s[i - 1]))
      throw InputError(path + ": time stamps go backwards or repeat at frame " + std::to_string(t.frame[i]) + " (" +
                       std::to_string(t.t_s[i - 1]) + " s then " + std::to_string(t.t_s[i]) +
                       " s); metrics need increasing time");
}

// Zero-phase Gaussian low-pass, edges mirrored.
std::vector<Eigen::Vector3d> Smooth(const std::vector<Eigen::Vector3d>& x, double sigma_samples) {
  if (sigma_samples < 0.3 || x.size() < 3) return x;
  const int r = static_cast<int>(std::ceil(3 * sigma_samples));
  std::vector<double> w(2 * r + 1);
  for (int k = -r; k <= r; ++k) w[k + r] = std::exp(-0.5 * k * k / (sigma_samples * sigma_samples));
  const int n = static_cast<int>(x.size());
  std::vector<Eigen::Vector3d> y(n);
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3d s = Eigen::Vector3d::Zero();
    double ws = 0;
    for (int k = -r; k <= r; ++k) {
      int j = i + k;
      // Odd reflection about the end point keeps the end's slope (a plain
      // mirror would flatten the velocity there).
      Eigen::Vector3d v;
      if (j < 0) v = 2 * x[0] - x[std::min(n - 1, -j)];
      else if (j >= n) v = 2 * x[n - 1] - x[std::max(0, 2 * (n - 1) - j)];
      else v = x[j];
      s += w[k + r] * v;
      ws += w[k + r];
    }
    y[i] = s / ws;
  }
  return y;
}

std::vector<Eigen::Vector3d> Derivative(const std::vector<Eigen::Vector3d>& x, double dt) {
  const size_t n = x.size();
  std::vector<Eigen::Vector3d> d(n, Eigen::Vector3d::Zero());
  if (n < 2) return d;
  for (size_t i = 0; i < n; ++i) {
    const size_t a = i == 0 ? 0 : i - 1, b = i + 1 == n ? n - 1 : i + 1;
    d[i] = (x[b] - x[a]) / ((b - a) * dt);
  }
  return d;
}

double ConvexHullVolume(const std::vector<Eigen::Vector3d>& pts) {
  if (pts.size() < 4) return 0.0;
  // Qhull (Debian's libqhull-r) rather than a hand-written 3D hull.
  std::vector<coordT> coords;
  coords.reserve(pts.size() * 3);
  for (const auto& p : pts) coords.insert(coords.end(), {p.x(), p.y(), p.z()});
  qhT qh_qh;
  qhT* qh = &qh_qh;
  QHULL_LIB_CHECK
  qh_zero(qh, nullptr);
  char flags[] = "qhull FA Qt";
  const int err = qh_new_qhull(qh, 3, static_cast<int>(pts.size()), coords.data(), False, flags, nullptr, nullptr);
  const double vol = err ? 0.0 : qh->totvol;  // flat (coplanar) paths have no volume
  qh_freeqhull(qh, !qh_ALL);
  int curlong, totlong;
  qh_memfreeshort(qh, &curlong, &totlong);
  return vol;
}

}  // namespace

std::vector<Trajectory> LoadPoseFile(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw InputError("pose file '" + path + "': cannot open");
  std::string first;
  if (!std::getline(f, first) || first.empty()) throw InputError("pose file '" + path + "' is empty");
  std::map<std::string, Trajectory> by_name;
  std::vector<std::string> order;
  const std::string stem = fs::path(path).stem().string();
  auto traj = [&](const std::string& name) -> Trajectory& {
    if (!by_name.count(name)) {
      order.push_back(name);
      by_name[name].name = name;
    }
    return by_name[name];
  };
  int line_no = 1;
  if (first[0] == '{') {  // JSON Lines
    std::vector<std::string> lines{first};
    for (std::string l; std::getline(f, l);) lines.push_back(l);
    for (const std::string& line : lines) {
      const std::string where = path + ":" + std::to_string(line_no);
      if (line.empty()) {
        ++line_no;
        continue;
      }
      Json j;
      try {
        j = Json::parse(line);
      } catch (const std::exception& e) {
        throw InputError(where + ": not JSON (" + e.what() + ")");
      }
      if (!j.contains("time_s") || !j.contains("status")) throw InputError(where + ": needs time_s and status");
      Trajectory& t = traj(j.value("instrument", stem));
      t.t_s.push_back(j["time_s"].get<double>());
      t.status.push_back(j["status"].get<std::string>());
      t.frame.push_back(j.value("input_index", static_cast<int64_t>(t.frame.size())));
      const bool pose = (t.status.back() == "ok" || t.status.back() == "tracked") && j.contains("tip_in_cam_mm");
      t.has_pose.push_back(pose);
      t.tip_mm.push_back(pose ? Eigen::Vector3d(j["tip_in_cam_mm"][0], j["tip_in_cam_mm"][1], j["tip_in_cam_mm"][2])
                              : Eigen::Vector3d::Zero());
      t.axis.push_back(pose && j.contains("axis_in_cam")
                           ? Eigen::Vector3d(j["axis_in_cam"][0], j["axis_in_cam"][1], j["axis_in_cam"][2])
                           : Eigen::Vector3d::UnitZ());
      ++line_no;
    }
  } else {
    const auto header = SplitCsvLine(first);
    std::map<std::string, int> col;
    for (size_t i = 0; i < header.size(); ++i) col[header[i]] = static_cast<int>(i);
    for (const char* unit_hint : {"tip_x_m", "tip_x_cm", "tip_x", "x_m", "x_cm"})
      if (col.count(unit_hint))
        throw InputError("pose file '" + path + "': column '" + unit_hint +
                         "': lapose pose files give positions in millimetres (tip_x_mm, tip_y_mm, tip_z_mm)");
    for (const char* need : {"time_s", "status", "tip_x_mm", "tip_y_mm", "tip_z_mm"})
      if (!col.count(need))
        throw InputError("pose file '" + path + "': no column '" + need + "' (expected what lapose track --csv writes)");
    const bool has_axis = col.count("axis_x") && col.count("axis_y") && col.count("axis_z");
    std::string line;
    while (std::getline(f, line)) {
      ++line_no;
      if (line.empty()) continue;
      const std::string where = path + ":" + std::to_string(line_no);
      const auto v = SplitCsvLine(line);
      if (v.size() < header.size())
        throw InputError(where + ": " + std::to_string(v.size()) + " fields, the header has " +
                         std::to_string(header.size()));
      Trajectory& t = traj(col.count("instrument") ? v[col["instrument"]] : stem);
      t.t_s.push_back(ParseNumber(v[col["time_s"]], where + " time_s"));
      t.status.push_back(v[col["status"]]);
      t.frame.push_back(col.count("input_index") ? static_cast<int64_t>(ParseNumber(v[col["input_index"]], where))
                                                 : static_cast<int64_t>(t.frame.size()));
      const bool pose = (t.status.back() == "ok" || t.status.back() == "tracked") && !v[col["tip_x_mm"]].empty();
      t.has_pose.push_back(pose);
      t.tip_mm.push_back(pose ? Eigen::Vector3d(ParseNumber(v[col["tip_x_mm"]], where + " tip_x_mm"),
                                                ParseNumber(v[col["tip_y_mm"]], where + " tip_y_mm"),
                                                ParseNumber(v[col["tip_z_mm"]], where + " tip_z_mm"))
                              : Eigen::Vector3d::Zero());
      t.axis.push_back(pose && has_axis ? Eigen::Vector3d(ParseNumber(v[col["axis_x"]], where),
                                                          ParseNumber(v[col["axis_y"]], where),
                                                          ParseNumber(v[col["axis_z"]], where))
                                        : Eigen::Vector3d::UnitZ());
    }
  }
  std::vector<Trajectory> out;
  for (const auto& n : order) {
    CheckTimes(by_name[n], path);
    out.push_back(std::move(by_name[n]));
  }
  if (out.empty()) throw InputError("pose file '" + path + "' has a header but no frames");
  return out;
}

Trajectory LoadGroundTruthTrajectory(const std::string& dir, int camera) {
  const Dataset ds = Dataset::Open(dir);
  Trajectory t;
  t.name = "ground truth";
  for (const auto& r : ds.rows()) {
    if (r.camera != camera) continue;
    t.t_s.push_back(r.time_s);
    t.frame.push_back(r.frame);
    t.has_pose.push_back(r.visible);
    t.status.push_back(r.visible ? "ok" : "no_tool");
    t.tip_mm.push_back(r.tip_in_cam_mm);
    t.axis.push_back(r.axis_in_cam);
  }
  if (t.t_s.empty()) throw InputError("dataset '" + dir + "' has no frames of scope " + std::to_string(camera));
  CheckTimes(t, dir + "/ground_truth.csv");
  return t;
}

std::vector<char> SpikeFrames(const Trajectory& t, const MetricsOptions& o) {
  std::vector<char> spike(t.t_s.size(), 0);
  if (o.spike_min_mm <= 0) return spike;
  std::vector<size_t> tracked;
  for (size_t i = 0; i < t.t_s.size(); ++i)
    if (t.has_pose[i]) tracked.push_back(i);
  std::vector<double> dts;
  for (size_t i = 1; i < t.t_s.size(); ++i) dts.push_back(t.t_s[i] - t.t_s[i - 1]);
  const double frame_dt = Median(dts, 1.0 / 30);
  const int n = static_cast<int>(tracked.size());
  const int h = std::max(1, static_cast<int>(std::lround(o.spike_half_window_s / frame_dt)));
  if (n < 2 * h + 1) return spike;  // too short a run to tell a spike from motion
  // A Hampel identifier on the tip (no library in this project's set has one
  // for 3D time series): each tracked frame against the component-wise
  // median of the 2h+1 tracked frames around it (h: the half-window in
  // frames at the median frame rate; the window shifted inward at the ends),
  // the threshold the larger of spike_min_mm and 3 scaled MADs of the
  // window's distances to that median (its motion and jitter raise it). A
  // step, across a gap or not, keeps each side's majority: no spike.
  std::vector<double> xs, ys, zs, d;
  for (int k = 0; k < n; ++k) {
    const int a = std::clamp(k - h, 0, n - 2 * h - 1);
    xs.clear(), ys.clear(), zs.clear();
    for (int m = a; m <= a + 2 * h; ++m) {
      const Eigen::Vector3d& p = t.tip_mm[tracked[m]];
      xs.push_back(p.x()), ys.push_back(p.y()), zs.push_back(p.z());
    }
    const Eigen::Vector3d med(Median(xs, 0), Median(ys, 0), Median(zs, 0));
    d.clear();
    for (int m = a; m <= a + 2 * h; ++m) d.push_back((t.tip_mm[tracked[m]] - med).norm());
    const double mad = Median(d, 0);
    if ((t.tip_mm[tracked[k]] - med).norm() > std::max(o.spike_min_mm, 3 * 1.4826 * mad)) spike[tracked[k]] = 1;
  }
  return spike;
}

std::vector<Segment> Segments(const Trajectory& t, const MetricsOptions& o, int* spike_frames) {
  std::vector<double> dts;
  for (size_t i = 1; i < t.t_s.size(); ++i) dts.push_back(t.t_s[i] - t.t_s[i - 1]);
  const double fs = o.resample_hz > 0 ? o.resample_hz : (dts.empty() ? 30.0 : 1.0 / Median(dts, 1.0 / 30));
  const double dt = 1.0 / fs;
  // The frames whose poses are used: tracked and not spikes. Frames without
  // one between two of them closer than max_gap_s are bridged (the linear
  // resampling below runs across them); a longer gap splits.
  const std::vector<char> spike = SpikeFrames(t, o);
  if (spike_frames) *spike_frames = static_cast<int>(std::count(spike.begin(), spike.end(), 1));
  std::vector<size_t> used;
  for (size_t i = 0; i < t.t_s.size(); ++i)
    if (t.has_pose[i] && !spike[i]) used.push_back(i);
  std::vector<Segment> out;
  size_t a = 0;
  while (a < used.size()) {
    size_t b = a;
    while (b + 1 < used.size() && t.t_s[used[b + 1]] - t.t_s[used[b]] <= o.max_gap_s) ++b;
    if (b > a) {
      const size_t i = used[a], j = used[b];
      Segment s;
      s.t0_s = t.t_s[i];
      s.dt_s = dt;
      const int n = static_cast<int>(std::floor((t.t_s[j] - t.t_s[i]) / dt + 1e-9)) + 1;
      size_t k = a;  // resample between used[k] and used[k + 1]
      for (int m = 0; m < n; ++m) {
        const double tm = t.t_s[i] + m * dt;
        while (k + 1 < b && t.t_s[used[k + 1]] < tm) ++k;
        const size_t k0 = used[k], k1 = used[k + 1];
        const double w = std::clamp((tm - t.t_s[k0]) / (t.t_s[k1] - t.t_s[k0]), 0.0, 1.0);
        s.p.push_back((1 - w) * t.tip_mm[k0] + w * t.tip_mm[k1]);
        s.axis.push_back(((1 - w) * t.axis[k0] + w * t.axis[k1]).normalized());
      }
      // σ of a Gaussian whose response is −3 dB at the cutoff: σ_f = f_c / 1.1774.
      const double sigma_s = 1.0 / (2 * M_PI * o.smoothing_cutoff_hz / 1.1774);
      s.p = Smooth(s.p, sigma_s / dt);
      s.v = Derivative(s.p, dt);
      s.a = Derivative(s.v, dt);
      s.j = Derivative(s.a, dt);
      if (s.p.size() >= 2) out.push_back(std::move(s));
    }
    a = b + 1;
  }
  return out;
}

double LogDimensionlessJerk(const Segment& s) {
  // Balasubramanian et al. 2015: LDLJ = −ln( (T³ / v_peak²) ∫ |d²v/dt²|² dt ).
  double vpeak = 0, jj = 0;
  for (size_t i = 0; i < s.p.size(); ++i) {
    vpeak = std::max(vpeak, s.v[i].norm());
    jj += s.j[i].squaredNorm() * s.dt_s;
  }
  const double T = s.duration_s();
  if (vpeak <= 0 || T <= 0 || jj <= 0) return std::nan("");
  return -std::log(T * T * T / (vpeak * vpeak) * jj);
}

double Sparc(const std::vector<double>& speed, double dt, double fc, double thr) {
  // Spectral arc length (Balasubramanian et al. 2012, 2015): the arc length of
  // the normalised magnitude spectrum of the speed, up to the cutoff frequency
  // adapted to where the spectrum falls below the amplitude threshold.
  if (speed.size() < 4) return std::nan("");
  const int n = cv::getOptimalDFTSize(static_cast<int>(std::pow(2, std::ceil(std::log2(speed.size())) + 4)));
  cv::Mat x = cv::Mat::zeros(1, n, CV_64F);
  for (size_t i = 0; i < speed.size(); ++i) x.at<double>(0, static_cast<int>(i)) = speed[i];
  cv::Mat spec;
  cv::dft(x, spec, cv::DFT_COMPLEX_OUTPUT);
  const double df = 1.0 / (n * dt);
  std::vector<double> mag;
  for (int k = 0; k * df <= fc && k < n / 2; ++k) {
    const cv::Vec2d c = spec.at<cv::Vec2d>(0, k);
    mag.push_back(std::hypot(c[0], c[1]));
  }
  if (mag.empty() || mag[0] <= 0) return std::nan("");
  const double dc = mag[0];
  for (double& m : mag) m /= dc;
  int last = 0;
  for (int k = 0; k < static_cast<int>(mag.size()); ++k)
    if (mag[k] >= thr) last = k;
  const double fsel = std::max(1, last) * df;
  double arc = 0;
  for (int k = 1; k <= last; ++k) {
    const double dfn = df / fsel, dm = mag[k] - mag[k - 1];
    arc -= std::sqrt(dfn * dfn + dm * dm);
  }
  return arc;
}

Json ComputeMetrics(const Trajectory& t, const MetricsOptions& o) {
  o.Check();
  Json m;
  m["instrument"] = t.name;
  const int frames = static_cast<int>(t.t_s.size());
  int with_pose = 0;
  for (char h : t.has_pose) with_pose += h;
  m["frames"] = frames;
  m["frames_with_pose"] = with_pose;
  if (frames < 2) {
    m["error"] = "a single frame: no time, no motion";
    return m;
  }
  std::vector<double> dts;
  for (size_t i = 1; i < t.t_s.size(); ++i) dts.push_back(t.t_s[i] - t.t_s[i - 1]);
  const double frame_dt = Median(dts, 0.0);
  const double task_time = t.t_s.back() - t.t_s.front() + frame_dt;
  m["task_time_s"] = task_time;
  m["visible_time_s"] = with_pose * frame_dt;
  m["off_screen_time_s"] = std::max(0.0, task_time - with_pose * frame_dt);
  int spikes = 0;
  const auto segs = Segments(t, o, &spikes);
  if (segs.empty()) {
    m["error"] = "no two consecutive frames with a pose: motion metrics cannot be computed";
    return m;
  }
  double path = 0, depth = 0, time = 0, speed_sum = 0, acc_sum = 0, jerk_sum = 0, idle = 0;
  double ldlj_w = 0, sparc_w = 0, smooth_time = 0;
  int samples = 0, movements = 0, interior = 0;
  Eigen::Vector3d lo = segs[0].p[0], hi = segs[0].p[0];
  std::vector<Eigen::Vector3d> all;
  for (const auto& s : segs) {
    std::vector<double> speed;
    int run = 0;
    for (size_t i = 0; i < s.p.size(); ++i) {
      if (i > 0) {
        const Eigen::Vector3d d = s.p[i] - s.p[i - 1];
        path += d.norm();
        depth += std::abs(d.dot(s.axis[i]));  // along the shaft: in and out of the incision
      }
      const double sp = s.v[i].norm();
      speed.push_back(sp);
      speed_sum += sp;
      ++samples;
      // Differences at a segment's ends are one-sided; acceleration and jerk
      // are averaged over the interior, where they are central.
      if (s.p.size() > 8 && i >= 3 && i + 3 < s.p.size()) {
        acc_sum += s.a[i].norm();
        jerk_sum += s.j[i].norm();
        ++interior;
      }
      if (sp < o.idle_speed_mm_s) idle += s.dt_s;
      if (sp > o.movement_speed_mm_s) {
        ++run;
      } else {
        movements += run * s.dt_s >= o.min_movement_s && run > 0;
        run = 0;
      }
      lo = lo.cwiseMin(s.p[i]);
      hi = hi.cwiseMax(s.p[i]);
      all.push_back(s.p[i]);
    }
    movements += run > 0 && run * s.dt_s >= o.min_movement_s;
    time += s.duration_s();
    const double l = LogDimensionlessJerk(s), sp = Sparc(speed, s.dt_s, o.sparc_cutoff_hz, o.sparc_amplitude_threshold);
    if (std::isfinite(l) && std::isfinite(sp)) {
      ldlj_w += l * s.duration_s();
      sparc_w += sp * s.duration_s();
      smooth_time += s.duration_s();
    }
  }
  const double ref =
      o.reference_path_mm > 0 ? o.reference_path_mm : (segs.back().p.back() - segs.front().p.front()).norm();
  m["segments"] = segs.size();
  m["spike_frames"] = spikes;
  m["tracked_motion_time_s"] = time;
  m["path_length_mm"] = path;
  m["depth_path_length_mm"] = depth;
  m["economy_of_motion"] = ref > 0 ? path / ref : std::nan("");
  m["economy_reference_mm"] = ref;
  m["economy_reference"] = o.reference_path_mm > 0 ? "given (--reference-path-mm)" : "straight line, first to last position";
  m["mean_speed_mm_s"] = speed_sum / samples;
  m["mean_acceleration_mm_s2"] = interior ? acc_sum / interior : std::nan("");
  m["mean_jerk_mm_s3"] = interior ? jerk_sum / interior : std::nan("");
  m["log_dimensionless_jerk"] = smooth_time > 0 ? ldlj_w / smooth_time : std::nan("");
  m["sparc"] = smooth_time > 0 ? sparc_w / smooth_time : std::nan("");
  m["idle_time_s"] = idle;
  m["number_of_movements"] = movements;
  const Eigen::Vector3d box = hi - lo;
  m["working_volume_bbox_mm"] = {box.x(), box.y(), box.z()};
  m["working_volume_bbox_mm3"] = box.x() * box.y() * box.z();
  m["working_volume_hull_mm3"] = ConvexHullVolume(all);
  return m;
}

void WriteSessionReport(const std::vector<Session>& sessions, const MetricsOptions& o, const std::string& dir) {
  std::filesystem::create_directories(dir);
  const std::filesystem::path d(dir);
  WriteFileAtomically((d / "metrics.json").string(), SessionsToJson(sessions, o).dump(2) + "\n");
  WriteFileAtomically((d / "metrics.csv").string(), SessionsToCsv(sessions));
  WriteFileAtomically((d / "report.html").string(), RenderReport(sessions, o));
}

int ComputeSessionMetrics(Session* session, const MetricsOptions& o) {
  int usable = 0;
  session->metrics["instruments"] = Json::array();
  for (const auto& t : session->instruments) {
    Json m = ComputeMetrics(t, o);
    usable += !m.contains("error");
    session->metrics["instruments"].push_back(std::move(m));
  }
  if (session->instruments.size() == 2)
    session->metrics["bimanual"] = ComputeBimanualMetrics(session->instruments[0], session->instruments[1], o);
  return usable;
}

Json ComputeBimanualMetrics(const Trajectory& a, const Trajectory& b, const MetricsOptions& o) {
  // Both speed profiles on one time base: a's resampled segments, b's speed
  // interpolated at those times where b is tracked too.
  const auto sa = Segments(a, o), sb = Segments(b, o);
  std::vector<double> va, vb, dist;
  for (const auto& s : sa)
    for (size_t i = 0; i < s.p.size(); ++i) {
      const double t = s.t0_s + i * s.dt_s;
      for (const auto& q : sb) {
        const double x = (t - q.t0_s) / q.dt_s;
        if (x < 0 || x > q.p.size() - 1) continue;
        const size_t k = std::min(static_cast<size_t>(x), q.p.size() - 2);
        const double w = x - k;
        va.push_back(s.v[i].norm());
        vb.push_back((1 - w) * q.v[k].norm() + w * q.v[k + 1].norm());
        dist.push_back((s.p[i] - ((1 - w) * q.p[k] + w * q.p[k + 1])).norm());
        break;
      }
    }
  Json m;
  m["instruments"] = {a.name, b.name};
  m["common_time_s"] = sa.empty() ? 0.0 : va.size() * sa[0].dt_s;
  auto path_length = [](const std::vector<Segment>& segs) {
    double len = 0;
    for (const auto& s : segs)
      for (size_t i = 1; i < s.p.size(); ++i) len += (s.p[i] - s.p[i - 1]).norm();
    return len;
  };
  const double pa = path_length(sa), pb = path_length(sb);
  m["handedness_ratio"] = pa + pb > 0 ? pa / (pa + pb) : std::nan("");
  if (va.size() < 3) {
    m["error"] = "the two instruments are tracked together for fewer than 3 samples";
    return m;
  }
  // Pearson correlation of the speed profiles over the common time. (Not the
  // correlation of positions, nor a covariance left unnormalised.)
  const double ma = Mean(va), mb = Mean(vb);
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < va.size(); ++i) {
    sab += (va[i] - ma) * (vb[i] - mb);
    saa += (va[i] - ma) * (va[i] - ma);
    sbb += (vb[i] - mb) * (vb[i] - mb);
  }
  m["bimanual_dexterity"] = saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : std::nan("");
  m["inter_tool_distance_mean_mm"] = Mean(dist);
  m["inter_tool_distance_min_mm"] = *std::min_element(dist.begin(), dist.end());
  return m;
}

}  // namespace lapose
