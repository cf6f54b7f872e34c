// The session report: one self-contained HTML file (inline CSS and SVG, no
// script, nothing fetched), so it opens anywhere, offline, and prints.
#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include "lapose/metrics/metrics.h"

namespace lapose {
namespace {

struct Series {
  std::string name;
  std::vector<double> x, y;  // NaN in y breaks the line
  std::string colour;
};

const char* kColours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"};

std::string Esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else if (c == '"') o += "&quot;";
    else o += c;
  }
  return o;
}

std::string Fmt(double v, int prec = 3) {
  if (!std::isfinite(v)) return "–";
  std::ostringstream s;
  s.precision(prec);
  s << v;
  return s.str();
}

// A line chart as inline SVG; `id` lets tests find it.
std::string Chart(const std::string& id, const std::string& title, const std::string& xlabel,
                  const std::string& ylabel, const std::vector<Series>& series, int w = 460, int h = 300,
                  bool equal_axes = false) {
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto& s : series)
    for (size_t i = 0; i < s.x.size(); ++i)
      if (std::isfinite(s.x[i]) && std::isfinite(s.y[i])) {
        x0 = std::min(x0, s.x[i]), x1 = std::max(x1, s.x[i]);
        y0 = std::min(y0, s.y[i]), y1 = std::max(y1, s.y[i]);
      }
  std::ostringstream o;
  o << "<svg id=\"" << id << "\" class=\"plot\" xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w << "\" height=\""
    << h << "\" viewBox=\"0 0 " << w << " " << h << "\">";
  o << "<text x=\"" << w / 2 << "\" y=\"16\" text-anchor=\"middle\" class=\"t\">" << Esc(title) << "</text>";
  if (x0 > x1) {
    o << "<text x=\"" << w / 2 << "\" y=\"" << h / 2 << "\" text-anchor=\"middle\">no data</text></svg>";
    return o.str();
  }
  if (x1 - x0 < 1e-9) x1 = x0 + 1;
  if (y1 - y0 < 1e-9) y1 = y0 + 1;
  const double L = 58, R = 12, T = 26, B = 40;
  double sx = (w - L - R) / (x1 - x0), sy = (h - T - B) / (y1 - y0);
  if (equal_axes) {
    const double s = std::min(sx, sy);
    sx = sy = s;
  }
  auto X = [&](double v) { return L + (v - x0) * sx; };
  auto Y = [&](double v) { return h - B - (v - y0) * sy; };
  o << "<rect x=\"" << L << "\" y=\"" << T << "\" width=\"" << w - L - R << "\" height=\"" << h - T - B
    << "\" fill=\"none\" stroke=\"#999\"/>";
  o << "<text x=\"" << L << "\" y=\"" << h - B + 14 << "\" class=\"a\">" << Fmt(x0) << "</text>";
  o << "<text x=\"" << w - R << "\" y=\"" << h - B + 14 << "\" class=\"a\" text-anchor=\"end\">" << Fmt(x1) << "</text>";
  o << "<text x=\"" << L - 4 << "\" y=\"" << h - B << "\" class=\"a\" text-anchor=\"end\">" << Fmt(y0) << "</text>";
  o << "<text x=\"" << L - 4 << "\" y=\"" << T + 10 << "\" class=\"a\" text-anchor=\"end\">" << Fmt(y1) << "</text>";
  o << "<text x=\"" << (L + w - R) / 2 << "\" y=\"" << h - 8 << "\" text-anchor=\"middle\" class=\"a\">" << Esc(xlabel)
    << "</text>";
  o << "<text x=\"12\" y=\"" << (T + h - B) / 2 << "\" class=\"a\" transform=\"rotate(-90 12 " << (T + h - B) / 2
    << ")\" text-anchor=\"middle\">" << Esc(ylabel) << "</text>";
  for (size_t k = 0; k < series.size(); ++k) {
    const auto& s = series[k];
    std::ostringstream pts;
    auto flush = [&] {
      if (!pts.str().empty())
        o << "<polyline fill=\"none\" stroke=\"" << s.colour << "\" stroke-width=\"1.5\" points=\"" << pts.str()
          << "\"/>";
      pts.str("");
    };
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.y[i]) || !std::isfinite(s.x[i])) {
        flush();
        continue;
      }
      pts << Fmt(X(s.x[i]), 6) << "," << Fmt(Y(s.y[i]), 6) << " ";
    }
    flush();
    o << "<text x=\"" << L + 6 << "\" y=\"" << T + 14 + 14 * k << "\" fill=\"" << s.colour << "\" class=\"a\">"
      << Esc(s.name) << "</text>";
  }
  o << "</svg>";
  return o.str();
}

std::string Histogram(const std::string& id, const std::string& title, const std::vector<double>& v,
                      const std::string& xlabel) {
  const int bins = 30, w = 460, h = 300;
  std::ostringstream o;
  if (v.empty()) return Chart(id, title, xlabel, "frames", {});
  const double hi = std::max(1e-9, *std::max_element(v.begin(), v.end()));
  std::vector<int> c(bins, 0);
  for (double x : v) ++c[std::min(bins - 1, static_cast<int>(x / hi * bins))];
  const int cmax = *std::max_element(c.begin(), c.end());
  o << "<svg id=\"" << id << "\" class=\"plot\" xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w << "\" height=\""
    << h << "\"><text x=\"" << w / 2 << "\" y=\"16\" text-anchor=\"middle\" class=\"t\">" << Esc(title) << "</text>";
  for (int b = 0; b < bins; ++b) {
    const double bh = (h - 70.0) * c[b] / std::max(1, cmax);
    o << "<rect x=\"" << 50 + b * (w - 70.0) / bins << "\" y=\"" << h - 40 - bh << "\" width=\""
      << (w - 70.0) / bins - 1 << "\" height=\"" << bh << "\" fill=\"#1f77b4\"/>";
  }
  o << "<text x=\"50\" y=\"" << h - 26 << "\" class=\"a\">0</text><text x=\"" << w - 20 << "\" y=\"" << h - 26
    << "\" class=\"a\" text-anchor=\"end\">" << Fmt(hi) << "</text><text x=\"" << w / 2 << "\" y=\"" << h - 8
    << "\" class=\"a\" text-anchor=\"middle\">" << Esc(xlabel) << "</text></svg>";
  return o.str();
}

std::string StatusStrip(const std::string& id, const Trajectory& t) {
  const int w = 940, h = 60;
  std::ostringstream o;
  o << "<svg id=\"" << id << "\" class=\"plot\" xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w << "\" height=\""
    << h << "\"><text x=\"4\" y=\"14\" class=\"a\">tracking status per frame: green ok, amber held, red no pose, "
    << "grey no tool</text>";
  const size_t n = t.t_s.size();
  for (size_t i = 0; i < n; ++i) {
    const std::string& s = t.status[i];
    const char* col = s == "ok" || s == "tracked" ? "#2ca02c" : s == "held" ? "#ffbf00" : s == "no_tool" ? "#aaaaaa" : "#d62728";
    o << "<rect x=\"" << 4 + (w - 8.0) * i / n << "\" y=\"22\" width=\"" << std::max(1.0, (w - 8.0) / n) + 0.2
      << "\" height=\"30\" fill=\"" << col << "\"/>";
  }
  o << "</svg>";
  return o.str();
}

}  // namespace

std::string RenderReport(const std::vector<Session>& sessions, const MetricsOptions& o) {
  std::ostringstream h;
  h << "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>lapose session report</title><style>"
       "body{font-family:sans-serif;margin:24px;color:#222}table{border-collapse:collapse;margin:8px 0}"
       "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}th{background:#f2f2f2}td:first-child{text-align:"
       "left}.t{font-size:13px;font-weight:bold}.a{font-size:11px}.plot{margin:4px;border:1px solid #eee}"
       ".row{display:flex;flex-wrap:wrap}.note{color:#666;font-size:12px}</style></head><body>";
  h << "<h1>lapose session report</h1><p class=\"note\">Motion metrics from 3D tooltip trajectories "
       "(definitions: docs/metrics.md). Trajectories are cut at pose gaps &gt; "
    << Fmt(o.max_gap_s) << " s (shorter ones bridged), "
    << (o.spike_min_mm > 0 ? "spikes over " + Fmt(o.spike_min_mm) + " mm from their neighbours' median left out, "
                           : std::string())
    << "resampled and low-passed at " << Fmt(o.smoothing_cutoff_hz)
    << " Hz before differentiation; idle below " << Fmt(o.idle_speed_mm_s) << " mm/s; a movement is above "
    << Fmt(o.movement_speed_mm_s) << " mm/s for at least " << Fmt(o.min_movement_s) << " s.</p>";
  // Metric table: one column per (session, instrument).
  const char* keys[] = {"task_time_s", "visible_time_s", "off_screen_time_s", "path_length_mm", "depth_path_length_mm",
                        "economy_of_motion", "mean_speed_mm_s", "mean_acceleration_mm_s2", "mean_jerk_mm_s3",
                        "log_dimensionless_jerk", "sparc", "idle_time_s", "number_of_movements",
                        "working_volume_bbox_mm3", "working_volume_hull_mm3", "frames", "frames_with_pose", "spike_frames"};
  h << "<h2>Metrics</h2><table id=\"metrics\"><tr><th>metric</th>";
  for (const auto& s : sessions)
    for (const auto& m : s.metrics["instruments"]) h << "<th>" << Esc(s.label) << "<br>" << Esc(m["instrument"].get<std::string>()) << "</th>";
  h << "</tr>";
  for (const char* k : keys) {
    h << "<tr><td>" << k << "</td>";
    for (const auto& s : sessions)
      for (const auto& m : s.metrics["instruments"])
        h << "<td>" << (m.contains(k) && m[k].is_number() ? Fmt(m[k].get<double>(), 4) : std::string("–")) << "</td>";
    h << "</tr>";
  }
  h << "</table>";
  for (const auto& s : sessions) {
    for (const auto& m : s.metrics["instruments"])
      if (m.contains("error")) h << "<p><b>" << Esc(s.label) << " / " << Esc(m["instrument"].get<std::string>()) << ":</b> " << Esc(m["error"].get<std::string>()) << "</p>";
    if (s.metrics.contains("bimanual")) {
      const Json& b = s.metrics["bimanual"];
      h << "<p><b>" << Esc(s.label) << ", two instruments:</b> bimanual dexterity (speed correlation) "
        << (b.contains("bimanual_dexterity") && b["bimanual_dexterity"].is_number() ? Fmt(b["bimanual_dexterity"].get<double>()) : "–")
        << ", handedness ratio " << (b["handedness_ratio"].is_number() ? Fmt(b["handedness_ratio"].get<double>()) : "–")
        << ", inter-tool distance mean "
        << (b.contains("inter_tool_distance_mean_mm") ? Fmt(b["inter_tool_distance_mean_mm"].get<double>()) : "–")
        << " mm</p>";
    }
  }
  int sid = 0;
  for (const auto& s : sessions) {
    h << "<h2>" << Esc(s.label) << "</h2>";
    // 3D path, three views, estimate and (when given) ground truth.
    std::vector<Series> views[3];
    const int ax[3][2] = {{0, 1}, {0, 2}, {2, 1}};
    const char* names[3][2] = {{"x (mm)", "y (mm)"}, {"x (mm)", "z (mm)"}, {"z (mm)", "y (mm)"}};
    int ci = 0;
    auto add_path = [&](const Trajectory& t, const std::string& colour, const std::string& name) {
      for (int v = 0; v < 3; ++v) {
        Series se{name, {}, {}, colour};
        for (size_t i = 0; i < t.t_s.size(); ++i) {
          se.x.push_back(t.has_pose[i] ? t.tip_mm[i][ax[v][0]] : std::nan(""));
          se.y.push_back(t.has_pose[i] ? t.tip_mm[i][ax[v][1]] : std::nan(""));
        }
        views[v].push_back(se);
      }
    };
    if (!s.ground_truth.t_s.empty()) add_path(s.ground_truth, "#999999", "ground truth");
    for (const auto& t : s.instruments) add_path(t, kColours[ci++ % 6], t.name);
    h << "<div class=\"row\">";
    for (int v = 0; v < 3; ++v)
      h << Chart("path" + std::to_string(sid) + "_" + std::to_string(v), std::string("tip path, ") + names[v][0] +
                     " vs " + names[v][1], names[v][0], names[v][1], views[v], 300, 300, true);
    h << "</div><div class=\"row\">";
    std::vector<Series> sp, ac;
    ci = 0;
    for (const auto& t : s.instruments) {
      Series a{t.name, {}, {}, kColours[ci % 6]}, b{t.name, {}, {}, kColours[ci % 6]};
      ++ci;
      for (const auto& g : Segments(t, o)) {
        for (size_t i = 0; i < g.p.size(); ++i) {
          a.x.push_back(g.t0_s + i * g.dt_s);
          a.y.push_back(g.v[i].norm());
          b.x.push_back(g.t0_s + i * g.dt_s);
          b.y.push_back(g.a[i].norm());
        }
        a.x.push_back(std::nan("")), a.y.push_back(std::nan(""));
        b.x.push_back(std::nan("")), b.y.push_back(std::nan(""));
      }
      sp.push_back(a);
      ac.push_back(b);
    }
    h << Chart("speed" + std::to_string(sid), "speed", "time (s)", "mm/s", sp)
      << Chart("accel" + std::to_string(sid), "acceleration", "time (s)", "mm/s²", ac) << "</div>";
    for (size_t k = 0; k < s.instruments.size(); ++k)
      h << StatusStrip("status" + std::to_string(sid) + "_" + std::to_string(k), s.instruments[k]);
    if (!s.ground_truth.t_s.empty() && !s.instruments.empty()) {
      std::map<int64_t, size_t> gt_at;
      for (size_t i = 0; i < s.ground_truth.frame.size(); ++i) gt_at[s.ground_truth.frame[i]] = i;
      const Trajectory& t = s.instruments[0];
      Series e{"|tip error|", {}, {}, "#d62728"};
      std::vector<double> errs;
      for (size_t i = 0; i < t.t_s.size(); ++i) {
        auto it = gt_at.find(t.frame[i]);
        double err = std::nan("");
        if (t.has_pose[i] && it != gt_at.end() && s.ground_truth.has_pose[it->second]) {
          err = (t.tip_mm[i] - s.ground_truth.tip_mm[it->second]).norm();
          errs.push_back(err);
        }
        e.x.push_back(t.t_s[i]);
        e.y.push_back(err);
      }
      std::vector<double> sorted = errs;
      std::sort(sorted.begin(), sorted.end());
      h << "<p>against the ground truth: " << errs.size() << " frames, median tip error "
        << (sorted.empty() ? "–" : Fmt(sorted[sorted.size() / 2])) << " mm, P95 "
        << (sorted.empty() ? "–" : Fmt(sorted[static_cast<size_t>(0.95 * (sorted.size() - 1))])) << " mm</p>";
      h << "<div class=\"row\">" << Chart("error" + std::to_string(sid), "tip error over time", "time (s)", "mm", {e})
        << Histogram("errhist" + std::to_string(sid), "tip error distribution", errs, "mm") << "</div>";
    }
    ++sid;
  }
  h << "<p class=\"note\">Written by lapose " << LAPOSE_VERSION << ".</p></body></html>\n";
  return h.str();
}

Json SessionsToJson(const std::vector<Session>& sessions, const MetricsOptions& o) {
  Json j;
  j["options"] = {{"max_gap_s", o.max_gap_s},
                  {"resample_hz", o.resample_hz},
                  {"smoothing_cutoff_hz", o.smoothing_cutoff_hz},
                  {"idle_speed_mm_s", o.idle_speed_mm_s},
                  {"movement_speed_mm_s", o.movement_speed_mm_s},
                  {"min_movement_s", o.min_movement_s},
                  {"reference_path_mm", o.reference_path_mm},
                  {"sparc_cutoff_hz", o.sparc_cutoff_hz},
                  {"sparc_amplitude_threshold", o.sparc_amplitude_threshold},
                  {"spike_min_mm", o.spike_min_mm},
                  {"spike_half_window_s", o.spike_half_window_s}};
  j["sessions"] = Json::array();
  for (const auto& s : sessions) {
    Json e = s.metrics;
    e["label"] = s.label;
    j["sessions"].push_back(e);
  }
  return j;
}

std::string SessionsToCsv(const std::vector<Session>& sessions) {
  std::ostringstream c;
  c << "session,instrument,metric,value\n";
  for (const auto& s : sessions) {
    for (const auto& m : s.metrics["instruments"])
      for (auto it = m.begin(); it != m.end(); ++it)
        if (it.value().is_number())
          c << '"' << s.label << "\",\"" << m["instrument"].get<std::string>() << "\"," << it.key() << ','
            << it.value().get<double>() << '\n';
    if (s.metrics.contains("bimanual"))
      for (auto it = s.metrics["bimanual"].begin(); it != s.metrics["bimanual"].end(); ++it)
        if (it.value().is_number())
          c << '"' << s.label << "\",both," << it.key() << ',' << it.value().get<double>() << '\n';
  }
  return c.str();
}

}  // namespace lapose
