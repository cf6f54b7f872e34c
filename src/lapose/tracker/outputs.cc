#include "lapose/tracker/outputs.h"

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "lapose/util/error.h"

namespace lapose {

std::string TrackCsvHeader() {
  return "frame_id,input_index,time_s,capture_us,status,tip_x_mm,tip_y_mm,tip_z_mm,axis_x,axis_y,axis_z,confidence,"
         "points_found,p1_u,p1_v,point_residual_px,detect_ms,contour_ms,edges_ms,tip_pose_ms,latency_ms,instruments,incision_prior,reason,"
         "tip_u,tip_v\n";
}

namespace {
std::string Num(double v, int prec = 4) {
  if (!std::isfinite(v)) return "";
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", prec, v);
  return buf;
}
std::string CsvQuote(const std::string& s) {
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}
int Found(const TrackRecord& r) {
  int n = 0;
  for (const auto& p : r.points) n += p.present;
  return n;
}
}  // namespace

std::string TrackCsvRow(const TrackRecord& r) {
  std::ostringstream s;
  s << r.frame_id << ',' << r.input_index << ',' << Num(r.input_time_s, 6) << ',' << r.capture_us << ',' << r.status;
  for (int k = 0; k < 3; ++k) s << ',' << (r.has_pose ? Num(r.tip_in_cam_mm[k]) : "");
  for (int k = 0; k < 3; ++k) s << ',' << (r.has_pose ? Num(r.axis_in_cam[k], 6) : "");
  s << ',' << Num(r.confidence, 3) << ',' << Found(r) << ',' << (r.points[0].present ? Num(r.points[0].px.x, 2) : "")
    << ',' << (r.points[0].present ? Num(r.points[0].px.y, 2) : "") << ','
    << (r.point_residual_px >= 0 ? Num(r.point_residual_px, 3) : "") << ',' << Num(r.detect_ms, 3) << ','
    << Num(r.contour_ms, 3) << ',' << Num(r.edges_ms, 3) << ',' << Num(r.tip_pose_ms, 3) << ',' << Num(r.latency_ms, 3)
    << ',' << r.instruments << ',' << int(r.incision_prior) << ',' << CsvQuote(r.reason) << ','
    << (r.has_tip_px ? Num(r.tip_px.x, 2) : "") << ',' << (r.has_tip_px ? Num(r.tip_px.y, 2) : "") << '\n';
  return s.str();
}

std::string TrackJsonLine(const TrackRecord& r) {
  Json j = {{"frame_id", r.frame_id},
            {"input_index", r.input_index},
            {"time_s", r.input_time_s},
            {"capture_us", r.capture_us},
            {"status", r.status},
            {"instruments", r.instruments},
            {"incision_prior", r.incision_prior},
            {"points_reflected", r.points_reflected},
            {"faint_edges", r.faint_edges},
            {"confidence", r.confidence},
            {"latency_ms", r.latency_ms},
            {"stage_ms", {{"detect", r.detect_ms}, {"contour", r.contour_ms}, {"edges", r.edges_ms},
                          {"tip_pose", r.tip_pose_ms}}}};
  if (r.has_pose) {
    j["tip_in_cam_mm"] = {r.tip_in_cam_mm.x(), r.tip_in_cam_mm.y(), r.tip_in_cam_mm.z()};
    j["axis_in_cam"] = {r.axis_in_cam.x(), r.axis_in_cam.y(), r.axis_in_cam.z()};
  }
  if (r.has_tip_px) j["tip_px"] = {r.tip_px.x, r.tip_px.y};
  Json pts = Json::array();
  for (const auto& p : r.points)
    pts.push_back(p.present ? Json{p.px.x, p.px.y, p.confidence} : Json(nullptr));
  j["points_px"] = pts;
  if (r.has_pose) {
    Json pose_pts = Json::array();
    for (int k = 0; k < 5; ++k)
      pose_pts.push_back(r.pose_points_px[k] ? Json{r.pose_points_px[k]->x, r.pose_points_px[k]->y} : Json(nullptr));
    j["pose_points_px"] = pose_pts;
  }
  if (r.incision_cost >= 0 && r.incision_cost < 1e17) j["incision_cost"] = r.incision_cost;
  if (!r.reason.empty()) j["reason"] = r.reason;
  return j.dump() + "\n";
}

TrackWriter::TrackWriter(const std::string& path, const std::string& format) : path_(path) {
  std::string fmt = format;
  if (fmt == "auto") {
    const bool jsonl = path.size() >= 6 && (path.substr(path.size() - 6) == ".jsonl" || path.substr(path.size() - 5) == ".json");
    fmt = jsonl ? "jsonl" : "csv";
  }
  if (fmt != "csv" && fmt != "jsonl") throw InputError("output format '" + format + "': use csv or jsonl");
  csv_ = fmt == "csv";
  if (path == "-") {
    f_ = stdout;
  } else {
    f_ = std::fopen(path.c_str(), "w");
    if (!f_) throw InputError("cannot create '" + path + "' (does its folder exist and is it writable?)");
    owns_ = true;
  }
  if (csv_) std::fputs(TrackCsvHeader().c_str(), f_);
}

TrackWriter::~TrackWriter() {
  if (f_) std::fflush(f_);
  if (owns_ && f_) std::fclose(f_);
}

void TrackWriter::Write(const TrackRecord& r) {
  const std::string line = csv_ ? TrackCsvRow(r) : TrackJsonLine(r);
  if (std::fputs(line.c_str(), f_) < 0) throw std::runtime_error("writing '" + path_ + "' failed (disk full?)");
}

void TrackWriter::Flush() { std::fflush(f_); }

void DrawTrackOverlay(cv::Mat& img, const TrackRecord& r, const CameraModel& camera, double fps, double shaft_radius_mm) {
  const double scale = img.cols / 1920.0;
  const int thick = std::max(1, static_cast<int>(std::lround(2 * scale)));
  auto P = [](const cv::Point2d& p) { return cv::Point(static_cast<int>(std::lround(p.x * 16)), static_cast<int>(std::lround(p.y * 16))); };
  if (r.has_edges) {
    for (const auto* seg : {&r.left, &r.right})
      cv::line(img, P(seg->tip_px), P(seg->base_px), cv::Scalar(255, 200, 0), thick, cv::LINE_AA, 4);
  }
  for (int k = 0; k < 5; ++k) {
    if (!r.points[k].present) continue;
    cv::circle(img, P(r.points[k].px), static_cast<int>(6 * scale * 16), k == 0 ? cv::Scalar(0, 255, 0) : cv::Scalar(0, 220, 255),
               thick, cv::LINE_AA, 4);
  }
  if (r.has_pose) {
    // The estimated axis, projected: 40 mm from the tip toward the handle.
    const Eigen::Vector3d a = r.tip_in_cam_mm, b = r.tip_in_cam_mm + 40.0 * r.axis_in_cam;
    if (a.z() > 1 && b.z() > 1) {
      const cv::Scalar colour = r.status == "ok" || r.status == "tracked" ? cv::Scalar(60, 60, 255) : cv::Scalar(160, 160, 160);
      cv::line(img, P(camera.Project(a)), P(camera.Project(b)), colour, thick, cv::LINE_AA, 4);
      cv::circle(img, P(camera.Project(a)), static_cast<int>(9 * scale * 16), colour, thick, cv::LINE_AA, 4);
    }
    // Points 2-5 as the pose places them (pose_points_px): ticks on the axis,
    // beside the detector's rings, which can sit far from them along it.
    for (int k = 1; k < 5; ++k)
      if (r.pose_points_px[k])
        cv::circle(img, P(*r.pose_points_px[k]), static_cast<int>(3 * scale * 16), cv::Scalar(60, 60, 255), cv::FILLED, cv::LINE_AA, 4);
    (void)shaft_radius_mm;
  }
  char hud[256];
  if (r.has_pose)
    std::snprintf(hud, sizeof(hud), "frame %lld  %s  tip (%.1f, %.1f, %.1f) mm  %.1f fps  latency %.0f ms",
                  static_cast<long long>(r.frame_id), r.status.c_str(), r.tip_in_cam_mm.x(), r.tip_in_cam_mm.y(),
                  r.tip_in_cam_mm.z(), fps, r.latency_ms);
  else
    std::snprintf(hud, sizeof(hud), "frame %lld  %s  %.1f fps  latency %.0f ms", static_cast<long long>(r.frame_id),
                  r.status.c_str(), fps, r.latency_ms);
  const double fs = 0.9 * scale;
  cv::rectangle(img, cv::Rect(0, 0, img.cols, static_cast<int>(44 * scale)), cv::Scalar(0, 0, 0), cv::FILLED);
  cv::putText(img, hud, cv::Point(static_cast<int>(12 * scale), static_cast<int>(31 * scale)), cv::FONT_HERSHEY_SIMPLEX,
              fs, cv::Scalar(255, 255, 255), std::max(1, thick / 2 + 1), cv::LINE_AA);
}

DepthSmoothingSink::DepthSmoothingSink(const DepthSmoothingOptions& options, Tracker::Sink next)
    : o_(options), next_(std::move(next)) {
  o_.Check();
}

void DepthSmoothingSink::operator()(const TrackRecord& r, const cv::Mat& bgr) {
  if (!samples_.empty() && !(r.input_time_s > samples_.back().time_s) && r.input_sequence == samples_.back().segment)
    throw InputError("depth smoothing needs increasing frame times: frame " + std::to_string(r.input_index) + " at " +
                     std::to_string(r.input_time_s) + " s follows " + std::to_string(samples_.back().time_s) +
                     " s (does the input report its frame rate?)");
  records_.push_back(r);
  frames_.push_back(bgr);
  arrived_.push_back(std::chrono::steady_clock::now());
  samples_.push_back(
      {r.input_time_s, r.input_sequence, r.has_pose && (r.status == "ok" || r.status == "tracked"), r.tip_in_cam_mm});
  constexpr double kEps = 1e-6;
  // A record is final once a record beyond its window's right edge, or of
  // another segment, is here.
  auto beyond = [&](const DepthSample& a, const DepthSample& b) {
    return a.segment != b.segment || b.time_s - a.time_s > o_.half_window_s + kEps;
  };
  while (first_pending_ < records_.size() && beyond(samples_[first_pending_], samples_.back())) Emit();
  // Keep only what the pending records' windows can still reach (the newest
  // record is never final above, so one is pending).
  while (first_pending_ > 0 && beyond(samples_.front(), samples_[first_pending_])) {
    records_.pop_front();
    frames_.pop_front();
    arrived_.pop_front();
    samples_.pop_front();
    --first_pending_;
  }
}

void DepthSmoothingSink::Emit() {
  const size_t i = first_pending_++;
  TrackRecord r = records_[i];
  const Eigen::Vector3d tip = SmoothedTip(samples_, i, o_);
  if (samples_[i].measured && tip != r.tip_in_cam_mm) {
    r.tip_in_cam_mm = tip;  // along its ray: tip_px stays
    ++smoothed_;
  }
  delays_ms_.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - arrived_[i]).count());
  next_(r, frames_[i]);
}

void DepthSmoothingSink::Finish() {
  while (first_pending_ < records_.size()) Emit();
}

}  // namespace lapose
