// lapose metrics: skill metrics and the session report from pose files.
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "exe/cli.h"
#include "exe/commands.h"
#include "lapose/dataset/dataset.h"
#include "lapose/metrics/metrics.h"
#include "lapose/util/error.h"

namespace lapose {
namespace fs = std::filesystem;

int RunMetrics(int argc, char** argv) {
  CLI::App app("Motion metrics of surgical skill from 3D tooltip trajectories (pose files of lapose track, or a "
               "dataset's ground truth): DIR/metrics.json, DIR/metrics.csv and a self-contained DIR/report.html "
               "(docs/metrics.md).",
               "lapose metrics");
  std::vector<std::string> inputs;
  std::string out, ground_truth;
  bool compare = false;
  MetricsOptions o;
  app.add_option("POSES", inputs, "pose files (CSV or JSON Lines from lapose track; one per instrument, or one with an "
                                  "'instrument' column) or a dataset folder (its ground truth)")
      ->required();
  app.add_option("--out", out, "output folder")->required();
  app.add_flag("--compare", compare, "each input is a session of its own (e.g. trainee.csv expert.csv), side by side");
  app.add_option("--ground-truth", ground_truth, "dataset folder whose ground truth the (first) session is compared with");
  app.add_option("--max-gap-s", o.max_gap_s,
                 "tracked frames farther apart than this split the trajectory; shorter gaps are bridged (s)")
      ->capture_default_str();
  app.add_option("--spike-min-mm", o.spike_min_mm,
                 "leave out a tip farther than this from the median of the tips within --spike-half-window-s either "
                 "side (mm; 0: off)")
      ->capture_default_str();
  app.add_option("--spike-half-window-s", o.spike_half_window_s,
                 "the spike test's neighbourhood, either side (s; at least one frame)")
      ->capture_default_str();
  app.add_option("--resample-hz", o.resample_hz, "resampling rate (0: the input's frame rate)")->capture_default_str();
  app.add_option("--smoothing-cutoff-hz", o.smoothing_cutoff_hz, "low-pass cutoff before differentiation (Hz)")
      ->capture_default_str();
  app.add_option("--idle-speed-mm-s", o.idle_speed_mm_s, "idle below this speed (mm/s)")->capture_default_str();
  app.add_option("--movement-speed-mm-s", o.movement_speed_mm_s, "a movement is faster than this (mm/s) ...")
      ->capture_default_str();
  app.add_option("--min-movement-s", o.min_movement_s, "... for at least this long (s)")->capture_default_str();
  app.add_option("--reference-path-mm", o.reference_path_mm,
                 "economy of motion reference path (mm; 0: straight line first to last position)")
      ->capture_default_str();
  bool exit_now;
  const int rc = ParseOrExit(app, argc, argv, &exit_now);
  if (exit_now) return rc;
  o.Check();
  auto load = [&](const std::string& in) {
    if (fs::is_directory(in)) return std::vector<Trajectory>{LoadGroundTruthTrajectory(in)};
    return LoadPoseFile(in);
  };
  std::vector<Session> sessions;
  if (compare) {
    for (const auto& in : inputs) sessions.push_back({fs::path(in).stem().string(), load(in), {}, {}});
  } else {
    Session s;
    s.label = inputs.size() == 1 ? fs::path(inputs[0]).stem().string() : "session";
    for (const auto& in : inputs)
      for (auto& t : load(in)) s.instruments.push_back(std::move(t));
    sessions.push_back(std::move(s));
  }
  if (!ground_truth.empty()) sessions[0].ground_truth = LoadGroundTruthTrajectory(ground_truth);
  int usable = 0;
  for (auto& s : sessions) {
    usable += ComputeSessionMetrics(&s, o);
    for (size_t i = 0; i < s.instruments.size(); ++i) {
      const Json& m = s.metrics["instruments"][i];
      if (m.contains("error"))
        std::fprintf(stderr, "metrics: %s / %s: %s\n", s.label.c_str(), s.instruments[i].name.c_str(),
                     m["error"].get<std::string>().c_str());
    }
  }
  WriteSessionReport(sessions, o, out);
  for (const auto& s : sessions)
    for (const auto& m : s.metrics["instruments"])
      if (!m.contains("error"))
        std::printf("%s / %s: task %.1f s, path %.1f mm, mean speed %.1f mm/s, idle %.1f s, %d movements, SPARC %.2f\n",
                    s.label.c_str(), m["instrument"].get<std::string>().c_str(), m["task_time_s"].get<double>(),
                    m["path_length_mm"].get<double>(), m["mean_speed_mm_s"].get<double>(),
                    m["idle_time_s"].get<double>(), m["number_of_movements"].get<int>(),
                    m["sparc"].is_number() ? m["sparc"].get<double>() : std::nan(""));
  std::printf("wrote %s/metrics.json, metrics.csv, report.html\n", out.c_str());
  if (!usable) {
    std::fprintf(stderr, "metrics: no instrument has enough tracked motion for metrics (see the messages above)\n");
    return 4;
  }
  return 0;
}

}  // namespace lapose
