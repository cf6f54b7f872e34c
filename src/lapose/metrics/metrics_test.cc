#include "lapose/metrics/metrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "lapose/util/error.h"

namespace lapose {
namespace {
namespace fs = std::filesystem;

Trajectory Make(const std::string& name, double duration_s, double fps,
                const std::function<Eigen::Vector3d(double)>& f) {
  Trajectory t;
  t.name = name;
  const int n = static_cast<int>(std::round(duration_s * fps)) + 1;
  for (int i = 0; i < n; ++i) {
    const double ts = i / fps;
    t.t_s.push_back(ts);
    t.tip_mm.push_back(f(ts));
    t.axis.push_back(Eigen::Vector3d(0, 0, 1));
    t.has_pose.push_back(1);
    t.status.push_back("ok");
    t.frame.push_back(i);
  }
  return t;
}

// A circle of radius R at constant speed v: |v| = v, |a| = v²/R, |j| = v³/R².
TEST(Metrics, CircleAtConstantSpeedMatchesClosedForm) {
  const double R = 20, v = 30, T = 12;
  const Trajectory t = Make("circle", T, 30, [&](double s) {
    const double w = v / R;
    return Eigen::Vector3d(R * std::cos(w * s), R * std::sin(w * s), 80);
  });
  const Json m = ComputeMetrics(t, MetricsOptions());
  EXPECT_NEAR(m["path_length_mm"].get<double>(), v * T, 0.01 * v * T);
  EXPECT_NEAR(m["mean_speed_mm_s"].get<double>(), v, 0.01 * v);
  EXPECT_NEAR(m["mean_acceleration_mm_s2"].get<double>(), v * v / R, 0.03 * v * v / R);
  EXPECT_NEAR(m["mean_jerk_mm_s3"].get<double>(), v * v * v / (R * R), 0.06 * v * v * v / (R * R));
  EXPECT_NEAR(m["idle_time_s"].get<double>(), 0.0, 1e-9);
  EXPECT_EQ(m["number_of_movements"].get<int>(), 1);
  EXPECT_NEAR(m["depth_path_length_mm"].get<double>(), 0.0, 1e-6);  // motion across the shaft only
  EXPECT_NEAR(m["off_screen_time_s"].get<double>(), 0.0, 1e-9);
  // Flat circle: bounding box 2R × 2R × 0, hull volume 0.
  EXPECT_NEAR(m["working_volume_bbox_mm"][0].get<double>(), 2 * R, 0.15);  // the low-pass shrinks it by 0.2 %
  EXPECT_NEAR(m["working_volume_hull_mm3"].get<double>(), 0.0, 1.0);
}

// Minimum-jerk reach over D in T: path D, peak speed 1.875 D/T, and
// ∫|j|² dt = 720 D²/T⁵, so LDLJ = −ln(720 / 1.875²) = −5.32 whatever D and T.
TEST(Metrics, MinimumJerkReachMatchesClosedForm) {
  const double D = 60, T = 1.5;
  const Trajectory t = Make("reach", T, 120, [&](double s) {
    const double u = s / T;
    return Eigen::Vector3d(D * (10 * std::pow(u, 3) - 15 * std::pow(u, 4) + 6 * std::pow(u, 5)), 0, 90);
  });
  MetricsOptions o;
  o.smoothing_cutoff_hz = 30;  // a clean signal: smoothing would only flatten the jerk
  const Json m = ComputeMetrics(t, o);
  EXPECT_NEAR(m["path_length_mm"].get<double>(), D, 0.01 * D);
  EXPECT_NEAR(m["economy_of_motion"].get<double>(), 1.0, 0.01);
  EXPECT_NEAR(m["log_dimensionless_jerk"].get<double>(), -std::log(720 / (1.875 * 1.875)), 0.15);
  const double sparc_smooth = m["sparc"].get<double>();
  EXPECT_LT(sparc_smooth, -1.0);
  EXPECT_GT(sparc_smooth, -2.0);
  // The same reach with a 6 Hz tremor is less smooth by both measures.
  const Trajectory shaky = Make("shaky", T, 120, [&](double s) {
    const double u = s / T;
    return Eigen::Vector3d(D * (10 * std::pow(u, 3) - 15 * std::pow(u, 4) + 6 * std::pow(u, 5)) +
                               0.8 * std::sin(2 * M_PI * 6 * s),
                           0, 90);
  });
  const Json ms = ComputeMetrics(shaky, o);
  EXPECT_LT(ms["sparc"].get<double>(), sparc_smooth);
  EXPECT_LT(ms["log_dimensionless_jerk"].get<double>(), m["log_dimensionless_jerk"].get<double>());
}

TEST(Metrics, SmoothingKeepsTrackerJitterFromInflatingJerk) {
  uint64_t state = 12345;
  auto noise = [&] {  // uniform in ±0.3 mm, seeded
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return ((state >> 11) * (1.0 / 9007199254740992.0) - 0.5) * 0.6;
  };
  const double R = 20, v = 30;
  const Trajectory t = Make("noisy circle", 10, 30, [&](double s) {
    return Eigen::Vector3d(R * std::cos(v / R * s) + noise(), R * std::sin(v / R * s) + noise(), 80 + noise());
  });
  MetricsOptions raw;
  raw.smoothing_cutoff_hz = 1000;  // effectively none
  const Json mr = ComputeMetrics(t, raw), ms = ComputeMetrics(t, MetricsOptions());
  const double jerk_raw = mr["mean_jerk_mm_s3"].get<double>(), jerk = ms["mean_jerk_mm_s3"].get<double>();
  EXPECT_GT(jerk_raw, 30 * v * v * v / (R * R));  // jitter dominates without smoothing
  EXPECT_LT(jerk, jerk_raw / 10);                 // the default low-pass removes most of it
  // Path length: jitter adds length; smoothed, it is back near v·T.
  EXPECT_GT(mr["path_length_mm"].get<double>(), 1.04 * v * 10);
  EXPECT_NEAR(ms["path_length_mm"].get<double>(), v * 10, 0.05 * v * 10);
}

TEST(Metrics, GapsSplitSegmentsAndCountAsOffScreen) {
  Trajectory t = Make("gappy", 4, 30, [](double s) { return Eigen::Vector3d(10 * s, 0, 90); });
  for (size_t i = 30; i < 60; ++i) {  // one second without pose
    t.has_pose[i] = 0;
    t.status[i] = "no_tool";
  }
  const Json m = ComputeMetrics(t, MetricsOptions());
  EXPECT_EQ(m["segments"].get<int>(), 2);
  EXPECT_NEAR(m["off_screen_time_s"].get<double>(), 1.0, 0.05);
  // The path does not bridge the gap (10 mm travelled unseen).
  EXPECT_NEAR(m["path_length_mm"].get<double>(), 40 - 10 - 10.0 / 30 * 2, 0.8);
}

TEST(Metrics, ShortHolesAreBridgedNotSplit) {
  // 10 mm/s along x; three frames without a pose (0.13 s between the tracked
  // neighbours, under max_gap_s): one segment, the path across the hole kept.
  Trajectory t = Make("holes", 4, 30, [](double s) { return Eigen::Vector3d(10 * s, 0, 90); });
  for (size_t i = 50; i < 53; ++i) {
    t.has_pose[i] = 0;
    t.status[i] = "no_pose";
  }
  const Json m = ComputeMetrics(t, MetricsOptions());
  EXPECT_EQ(m["segments"].get<int>(), 1);
  EXPECT_NEAR(m["path_length_mm"].get<double>(), 40.0, 0.2);
  EXPECT_EQ(m["spike_frames"].get<int>(), 0);
}

TEST(Metrics, SpikesAreLeftOutOfThePath) {
  // A circle (R 20 mm, 30 mm/s): at 10 fps one pose 40 % nearer along its
  // camera ray (a wholly wrong edge pair, ~41 mm off); at 30 fps that and a
  // 2-frame run 20 mm off (the half-window 0.1 s holds 3 frames there; the
  // window's own motion, 3 MADs, sets the threshold at ~13 mm here).
  const double R = 20, v = 30, T = 20;
  auto circle = [&](double s) { return Eigen::Vector3d(R * std::cos(v / R * s), R * std::sin(v / R * s), 100); };
  for (const double fps : {10.0, 30.0}) {
    const Trajectory clean = Make("clean", T, fps, circle);
    Trajectory t = clean;
    std::vector<size_t> bad = {57};
    t.tip_mm[57] *= 0.6;
    if (fps == 30) {
      bad = {57, 120, 121};
      t.tip_mm[120] += Eigen::Vector3d(0, 0, 20);
      t.tip_mm[121] += Eigen::Vector3d(0, 0, 20);
    }
    const std::vector<char> spikes = SpikeFrames(t, MetricsOptions());
    for (size_t i = 0; i < spikes.size(); ++i)
      EXPECT_EQ(spikes[i] != 0, std::count(bad.begin(), bad.end(), i) > 0) << fps << " fps, frame " << i;
    const Json m = ComputeMetrics(t, MetricsOptions()), m0 = ComputeMetrics(clean, MetricsOptions());
    EXPECT_EQ(m["spike_frames"].get<int>(), static_cast<int>(bad.size()));
    EXPECT_EQ(m0["spike_frames"].get<int>(), 0);
    const double path0 = m0["path_length_mm"].get<double>();
    EXPECT_NEAR(path0, v * T, 0.02 * v * T);
    EXPECT_NEAR(m["path_length_mm"].get<double>(), path0, 0.01 * path0) << fps;
    const double jerk0 = m0["mean_jerk_mm_s3"].get<double>();
    EXPECT_NEAR(m["mean_jerk_mm_s3"].get<double>(), jerk0, 0.05 * jerk0) << fps;
    // Without the test the spikes add to the path (the low-pass takes off
    // part of it) and dominate jerk.
    MetricsOptions off;
    off.spike_min_mm = 0;
    const Json m_off = ComputeMetrics(t, off);
    EXPECT_GT(m_off["path_length_mm"].get<double>(), path0 + 10) << fps;
    EXPECT_GT(m_off["mean_jerk_mm_s3"].get<double>(), 2 * jerk0) << fps;
  }
}

TEST(Metrics, QuickMotionAndStepsAreNotSpikes) {
  for (const double fps : {10.0, 30.0}) {
    // A 1 Hz swing of 30 mm amplitude (188 mm/s at its fastest) along x,
    // drifting in y, then a 70 mm step to a place held still.
    Trajectory t = Make("quick", 6, fps, [](double s) {
      const double x = s < 4 ? 30 * std::sin(2 * M_PI * s) : 70;
      return Eigen::Vector3d(x, 10 * s, 90);
    });
    const std::vector<char> spikes = SpikeFrames(t, MetricsOptions());
    EXPECT_EQ(std::count(spikes.begin(), spikes.end(), 1), 0) << fps << " fps";
    // The step inside a second without pose: still no spike either side.
    for (size_t i = 0; i < t.t_s.size(); ++i)
      if (t.t_s[i] > 3.5 && t.t_s[i] < 4.5) t.has_pose[i] = 0;
    const std::vector<char> across = SpikeFrames(t, MetricsOptions());
    EXPECT_EQ(std::count(across.begin(), across.end(), 1), 0) << fps << " fps, across a gap";
  }
}

TEST(Metrics, SpikeOptionsAreChecked) {
  MetricsOptions o;
  o.spike_min_mm = -1;
  EXPECT_THROW(o.Check(), InputError);
  o = MetricsOptions();
  o.spike_half_window_s = 0;
  EXPECT_THROW(o.Check(), InputError);
}

TEST(Metrics, BimanualDexterityIsTheSpeedCorrelation) {
  auto reach = [](double phase) {
    return [phase](double s) { return Eigen::Vector3d(30 * std::sin(2 * M_PI * 0.5 * s + phase), 0, 90); };
  };
  const Trajectory a = Make("left", 8, 30, reach(0)), b = Make("right", 8, 30, [](double s) {
    return Eigen::Vector3d(40 + 30 * std::sin(2 * M_PI * 0.5 * s), 10, 90);
  });
  const Json same = ComputeBimanualMetrics(a, b, MetricsOptions());
  EXPECT_NEAR(same["bimanual_dexterity"].get<double>(), 1.0, 1e-3);
  EXPECT_NEAR(same["handedness_ratio"].get<double>(), 0.5, 1e-3);
  EXPECT_NEAR(same["inter_tool_distance_mean_mm"].get<double>(), std::hypot(40.0, 10.0), 0.1);
  // Speed peaks where the other's speed is zero: correlation −1.
  const Trajectory c = Make("quarter", 8, 30, reach(M_PI / 2));
  EXPECT_LT(ComputeBimanualMetrics(a, c, MetricsOptions())["bimanual_dexterity"].get<double>(), -0.9);
}

TEST(Metrics, BadInputGivesClearErrorsNotNumbers) {
  const fs::path dir = fs::temp_directory_path() / "lapose_metrics_test";
  fs::create_directories(dir);
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream((dir / name).string()) << text;
    return (dir / name).string();
  };
  EXPECT_THROW(LoadPoseFile(write("empty.csv", "")), InputError);
  EXPECT_THROW(LoadPoseFile(write("header.csv", "time_s,status,tip_x_mm,tip_y_mm,tip_z_mm\n")), InputError);
  EXPECT_THROW(LoadPoseFile(write("units.csv", "time_s,status,tip_x_m,tip_y_m,tip_z_m\n0,ok,0.1,0.2,0.3\n")),
               InputError);
  EXPECT_THROW(LoadPoseFile(write("back.csv", "time_s,status,tip_x_mm,tip_y_mm,tip_z_mm\n0.1,ok,1,2,3\n0.0,ok,1,2,3\n")),
               InputError);
  EXPECT_THROW(LoadPoseFile(write("junk.csv", "time_s,status,tip_x_mm,tip_y_mm,tip_z_mm\n0.1,ok,abc,2,3\n")),
               InputError);
  EXPECT_THROW(LoadPoseFile(write("bad.jsonl", "{\"time_s\": 0, \"status\": \"ok\"}\n{oops\n")), InputError);
  // One frame, or no pose at all: a report that says so, not a number.
  const auto one = LoadPoseFile(write("one.csv", "time_s,status,tip_x_mm,tip_y_mm,tip_z_mm\n0,ok,1,2,3\n"));
  EXPECT_TRUE(ComputeMetrics(one[0], MetricsOptions()).contains("error"));
  const auto none = LoadPoseFile(write("none.csv", "time_s,status,tip_x_mm,tip_y_mm,tip_z_mm\n0,no_tool,,,\n0.1,no_tool,,,\n"));
  const Json m = ComputeMetrics(none[0], MetricsOptions());
  EXPECT_TRUE(m.contains("error"));
  EXPECT_FALSE(m.contains("path_length_mm"));
  // Two instruments in one file.
  const auto two = LoadPoseFile(write("two.csv", "time_s,status,tip_x_mm,tip_y_mm,tip_z_mm,instrument\n"
                                                 "0,ok,1,2,3,left\n0,ok,5,2,3,right\n0.1,ok,1,3,3,left\n"));
  ASSERT_EQ(two.size(), 2u);
  EXPECT_EQ(two[0].name, "left");
  EXPECT_EQ(two[0].t_s.size(), 2u);
  fs::remove_all(dir);
}

TEST(Report, IsSelfContainedAndHasEveryPlot) {
  Session s;
  s.label = "trainee";
  s.instruments.push_back(Make("tool", 5, 30, [](double t) { return Eigen::Vector3d(10 * std::sin(t), 5 * t, 90); }));
  s.ground_truth = s.instruments[0];
  s.metrics["instruments"] = Json::array({ComputeMetrics(s.instruments[0], MetricsOptions())});
  const std::string html = RenderReport({s}, MetricsOptions());
  for (const char* id : {"id=\"metrics\"", "id=\"path0_0\"", "id=\"path0_1\"", "id=\"path0_2\"", "id=\"speed0\"",
                         "id=\"accel0\"", "id=\"status0_0\"", "id=\"error0\"", "id=\"errhist0\""})
    EXPECT_NE(html.find(id), std::string::npos) << id;
  EXPECT_EQ(html.find("http://"), html.find("http://www.w3.org/2000/svg"));  // no external resource but the SVG namespace
  EXPECT_EQ(html.find("<script"), std::string::npos);
}

}  // namespace
}  // namespace lapose
