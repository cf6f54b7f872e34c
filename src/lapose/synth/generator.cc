#include "lapose/synth/generator.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <future>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "lapose/util/error.h"
#include "lapose/util/progress.h"
#include "lapose/util/random.h"

namespace lapose {
namespace fs = std::filesystem;
namespace {

Eigen::Vector3d V3(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }

// Relative path of a per-frame file, e.g. "images/cam0/000042.jpg" (always '/',
// so the ground truth reads the same on every platform).
std::string FramePath(const char* folder, int cam, int frame, const char* ext) {
  char buf[96];
  std::snprintf(buf, sizeof(buf), "%s/cam%d/%06d.%s", folder, cam, frame, ext);
  return buf;
}

void ToJson(const ScopeOptions& s, Json& j) {
  j = {{"azimuth_deg", s.azimuth_deg}, {"elevation_deg", s.elevation_deg}, {"distance_mm", s.distance_mm},
       {"roll_deg", s.roll_deg}, {"look_at_offset_mm", s.look_at_offset_mm}, {"hfov_deg", s.hfov_deg},
       {"distortion", s.distortion}, {"calibration_file", s.calibration_file},
       {"circular_field_probability", s.circular_field_probability},
       {"circular_field_radius", s.circular_field_radius}};
}

void FromJson(const Json& j, const std::string& where, ScopeOptions* s) {
  JsonFields f(j, where);
  f.Get("azimuth_deg", &s->azimuth_deg);
  f.Get("elevation_deg", &s->elevation_deg);
  f.Get("distance_mm", &s->distance_mm);
  f.Get("roll_deg", &s->roll_deg);
  f.Get("look_at_offset_mm", &s->look_at_offset_mm);
  f.Get("hfov_deg", &s->hfov_deg);
  f.Get("distortion", &s->distortion);
  f.Get("calibration_file", &s->calibration_file);
  f.Get("circular_field_probability", &s->circular_field_probability);
  f.Get("circular_field_radius", &s->circular_field_radius);
  f.Finish();
}

// Sequence s's instrument under appearance.instrument_variety (v): head
// lengths and radius ratios around the configured tool, and a finish wider
// than the v = 0 draws, which `look` already holds. Its own seeded stream, so
// that v changes how the instrument looks, never where it goes.
ToolGeometryOptions DrawInstrument(const GeneratorOptions& o, int sequence, ToolAppearance* look) {
  const double v = o.appearance.instrument_variety;
  Rng rng(MixSeed(o.seed, 0x7001, sequence));
  ToolGeometryOptions t = o.tool;
  auto scale = [&](double lo, double hi) { return rng.Uniform(1 + v * (lo - 1), 1 + v * (hi - 1)); };
  t.jaw_length_mm *= scale(0.6, 1.9);
  t.clevis_length_mm *= scale(0.7, 1.8);
  t.ring_length_mm *= scale(0.5, 2.0);
  t.ring_radius_ratio = std::clamp(t.ring_radius_ratio + v * rng.Uniform(-0.1, 0.1), 0.6, 1.0);
  t.clevis_radius_ratio = std::clamp(t.clevis_radius_ratio + v * rng.Uniform(-0.1, 0.1), 0.6, 1.0);
  // Real shafts run from matte black to a shiny dark grey; heads from dull
  // to polished steel.
  const float grey = static_cast<float>(rng.Uniform(0.006, 0.02 + v * 0.06));
  look->shaft_albedo = cv::Vec3f(grey * static_cast<float>(rng.Uniform(1.0, 1.2)), grey,
                                 grey * static_cast<float>(rng.Uniform(0.9, 1.1)));
  look->shaft_specular = static_cast<float>(rng.Uniform(0.15, 0.45 + v * 0.45));
  look->shaft_shininess = static_cast<float>(28.0 * scale(0.5, 2.0));
  const float metal = static_cast<float>(rng.Uniform(0.3 - v * 0.1, 0.55 + v * 0.25));
  look->metal_albedo = cv::Vec3f(metal, metal, metal * static_cast<float>(rng.Uniform(0.95, 1.08)));
  look->metal_specular = static_cast<float>(1.4 * scale(0.6, 1.3));
  t.Check();
  return t;
}

}  // namespace

GeneratorOptions::GeneratorOptions() {
  // Three scopes around the cube, clear of the instrument's incision side (-x).
  ScopeOptions a, b, c;
  a.azimuth_deg = -75;
  a.elevation_deg = 58;
  a.distance_mm = 105;
  a.distortion = {-0.12, 0.03, 0.0, 0.0, 0.0};
  b.azimuth_deg = 10;
  b.elevation_deg = 62;
  b.distance_mm = 110;
  b.roll_deg = 8;
  c.azimuth_deg = 80;
  c.elevation_deg = 52;
  c.distance_mm = 100;
  c.roll_deg = -6;
  c.distortion = {-0.06, 0.01, 0.0, 0.0, 0.0};
  scopes = {a, b, c};
}

Json GeneratorOptions::ToJson() const {
  Json j;
  j["frames"] = frames;
  j["seed"] = seed;
  j["sequence_frames"] = sequence_frames;
  j["fps"] = fps;
  j["image_width"] = image_width;
  j["image_height"] = image_height;
  j["scopes"] = Json::array();
  for (const auto& s : scopes) {
    Json js;
    lapose::ToJson(s, js);
    j["scopes"].push_back(js);
  }
  j["tool"] = {{"shaft_radius_mm", tool.shaft_radius_mm}, {"shaft_length_mm", tool.shaft_length_mm},
               {"ring_length_mm", tool.ring_length_mm}, {"ring_radius_ratio", tool.ring_radius_ratio},
               {"clevis_length_mm", tool.clevis_length_mm}, {"clevis_radius_ratio", tool.clevis_radius_ratio},
               {"jaw_length_mm", tool.jaw_length_mm}, {"max_jaw_opening_deg", tool.max_jaw_opening_deg}};
  j["workspace"] = {{"floor_size_mm", workspace.floor_size_mm}, {"lid_height_mm", workspace.lid_height_mm},
                    {"incision_mm", workspace.incision_mm}, {"cube_center_mm", workspace.cube_center_mm},
                    {"cube_size_mm", workspace.cube_size_mm}};
  j["motion"] = {{"speed_mm_s", motion.speed_mm_s}, {"roll_amplitude_deg", motion.roll_amplitude_deg},
                 {"animate_jaws", motion.animate_jaws}};
  j["render"] = {{"light_offset_mm", render.light_offset_mm}, {"light_radius_mm", render.light_radius_mm},
                 {"light_spot_exponent", render.light_spot_exponent}, {"ambient", render.ambient},
                 {"vignetting", render.vignetting}, {"shadows", render.shadows}, {"antialias", render.antialias},
                 {"read_noise", render.read_noise}, {"shot_noise", render.shot_noise},
                 {"motion_blur", render.motion_blur}, {"exposure_time_s", render.exposure_time_s}};
  j["appearance"] = {{"backgrounds", appearance.backgrounds}, {"background_dir", appearance.background_dir},
                     {"paths", appearance.paths}, {"schedule", appearance.schedule},
                     {"exposure_jitter", appearance.exposure_jitter},
                     {"exposure_drift", appearance.exposure_drift},
                     {"tool_absent_probability", appearance.tool_absent_probability},
                     {"instrument_variety", appearance.instrument_variety},
                     {"light_offset_jitter_mm", appearance.light_offset_jitter_mm}};
  j["output"] = {{"image_format", output.image_format}, {"jpeg_quality", output.jpeg_quality},
                 {"write_masks", output.write_masks}, {"write_yolo", output.write_yolo},
                 {"write_video", output.write_video}, {"point_spacing_mm", output.point_spacing_mm},
                 {"yolo_margin_px", output.yolo_margin_px}};
  return j;
}

void GeneratorOptions::UpdateFromJson(const Json& j, const std::string& where) {
  JsonFields f(j, where);
  f.Get("frames", &frames);
  f.Get("seed", &seed);
  f.Get("sequence_frames", &sequence_frames);
  f.Get("fps", &fps);
  f.Get("image_width", &image_width);
  f.Get("image_height", &image_height);
  f.GetObject("scopes", [&](const Json& a, const std::string& w) {
    if (!a.is_array() || a.empty()) throw InputError(w + ": expected a non-empty list of scopes");
    scopes.clear();
    for (size_t i = 0; i < a.size(); ++i) {
      ScopeOptions s;
      FromJson(a[i], w + "[" + std::to_string(i) + "]", &s);
      scopes.push_back(s);
    }
  });
  f.GetObject("tool", [&](const Json& o, const std::string& w) {
    JsonFields g(o, w);
    g.Get("shaft_radius_mm", &tool.shaft_radius_mm);
    g.Get("shaft_length_mm", &tool.shaft_length_mm);
    g.Get("ring_length_mm", &tool.ring_length_mm);
    g.Get("ring_radius_ratio", &tool.ring_radius_ratio);
    g.Get("clevis_length_mm", &tool.clevis_length_mm);
    g.Get("clevis_radius_ratio", &tool.clevis_radius_ratio);
    g.Get("jaw_length_mm", &tool.jaw_length_mm);
    g.Get("max_jaw_opening_deg", &tool.max_jaw_opening_deg);
    g.Finish();
  });
  f.GetObject("workspace", [&](const Json& o, const std::string& w) {
    JsonFields g(o, w);
    g.Get("floor_size_mm", &workspace.floor_size_mm);
    g.Get("lid_height_mm", &workspace.lid_height_mm);
    g.Get("incision_mm", &workspace.incision_mm);
    g.Get("cube_center_mm", &workspace.cube_center_mm);
    g.Get("cube_size_mm", &workspace.cube_size_mm);
    g.Finish();
  });
  f.GetObject("motion", [&](const Json& o, const std::string& w) {
    JsonFields g(o, w);
    g.Get("speed_mm_s", &motion.speed_mm_s);
    g.Get("roll_amplitude_deg", &motion.roll_amplitude_deg);
    g.Get("animate_jaws", &motion.animate_jaws);
    g.Finish();
  });
  f.GetObject("render", [&](const Json& o, const std::string& w) {
    JsonFields g(o, w);
    g.Get("light_offset_mm", &render.light_offset_mm);
    g.Get("light_radius_mm", &render.light_radius_mm);
    g.Get("light_spot_exponent", &render.light_spot_exponent);
    g.Get("ambient", &render.ambient);
    g.Get("vignetting", &render.vignetting);
    g.Get("shadows", &render.shadows);
    g.Get("antialias", &render.antialias);
    g.Get("read_noise", &render.read_noise);
    g.Get("shot_noise", &render.shot_noise);
    g.Get("motion_blur", &render.motion_blur);
    g.Get("exposure_time_s", &render.exposure_time_s);
    g.Finish();
  });
  f.GetObject("appearance", [&](const Json& o, const std::string& w) {
    JsonFields g(o, w);
    g.Get("backgrounds", &appearance.backgrounds);
    g.Get("background_dir", &appearance.background_dir);
    g.Get("paths", &appearance.paths);
    g.Get("schedule", &appearance.schedule);
    g.Get("exposure_jitter", &appearance.exposure_jitter);
    g.Get("exposure_drift", &appearance.exposure_drift);
    g.Get("tool_absent_probability", &appearance.tool_absent_probability);
    g.Get("instrument_variety", &appearance.instrument_variety);
    g.Get("light_offset_jitter_mm", &appearance.light_offset_jitter_mm);
    g.Finish();
  });
  f.GetObject("output", [&](const Json& o, const std::string& w) {
    JsonFields g(o, w);
    g.Get("image_format", &output.image_format);
    g.Get("jpeg_quality", &output.jpeg_quality);
    g.Get("write_masks", &output.write_masks);
    g.Get("write_yolo", &output.write_yolo);
    g.Get("write_video", &output.write_video);
    g.Get("point_spacing_mm", &output.point_spacing_mm);
    g.Get("yolo_margin_px", &output.yolo_margin_px);
    g.Finish();
  });
  f.Finish();
}

void GeneratorOptions::Check() const {
  if (frames < 1) throw InputError("frames must be at least 1");
  if (sequence_frames < 1) throw InputError("sequence_frames must be at least 1");
  if (!(fps > 0 && fps <= 1000)) throw InputError("fps must be in (0, 1000]");
  if (image_width < 64 || image_height < 64 || image_width > 8192 || image_height > 8192)
    throw InputError("image_width and image_height must be within 64..8192 pixels");
  if (scopes.empty()) throw InputError("scopes: at least one scope is needed");
  tool.Check();
  workspace.Check();
  motion.Check();
  render.Check();
  if (appearance.backgrounds.empty()) throw InputError("appearance.backgrounds is empty");
  for (const auto& b : appearance.backgrounds) {
    const auto kind = ParseBackgroundName(b);
    if (!kind)
      throw InputError("appearance.backgrounds: unknown kind '" + b +
                       "' (use suturing_pad, cholecystectomy, abdomen, plain_screen, user_images)");
    if (*kind == BackgroundKind::kUserImage) {
      if (appearance.background_dir.empty())
        throw InputError("appearance.backgrounds has user_images but appearance.background_dir is not set "
                         "(--background-dir DIR)");
      ListImages(appearance.background_dir);  // throws when missing or empty
    }
  }
  if (appearance.paths.empty()) throw InputError("appearance.paths is empty");
  if (appearance.schedule != "random" && appearance.schedule != "grid")
    throw InputError("appearance.schedule must be 'random' or 'grid', not '" + appearance.schedule + "'");
  for (const auto& p : appearance.paths)
    if (!ParsePathName(p))
      throw InputError("appearance.paths: unknown path '" + p + "' (use circle, sinusoid, spiral, waypoints, reach_grasp)");
  if (!(appearance.exposure_jitter >= 0 && appearance.exposure_jitter < 1 && appearance.exposure_drift >= 0 &&
        appearance.exposure_drift < 1))
    throw InputError("appearance.exposure_jitter and exposure_drift must be in [0, 1)");
  if (!(appearance.tool_absent_probability >= 0 && appearance.tool_absent_probability <= 1))
    throw InputError("appearance.tool_absent_probability must be in [0, 1]");
  if (!(appearance.instrument_variety >= 0 && appearance.instrument_variety <= 1))
    throw InputError("appearance.instrument_variety must be in [0, 1] (0: the configured instrument, 1: the widest spread)");
  if (!(appearance.light_offset_jitter_mm >= 0 && appearance.light_offset_jitter_mm <= 30))
    throw InputError("appearance.light_offset_jitter_mm must be in [0, 30] mm (0: the configured light on every frame)");
  if (output.image_format != "jpg" && output.image_format != "png")
    throw InputError("output.image_format must be 'jpg' or 'png', not '" + output.image_format + "'");
  if (output.jpeg_quality < 1 || output.jpeg_quality > 100) throw InputError("output.jpeg_quality must be 1..100");
  if (!(output.point_spacing_mm > 0)) throw InputError("output.point_spacing_mm must be positive");
  if (!(output.yolo_margin_px >= 1)) throw InputError("output.yolo_margin_px must be at least 1");
  // Impossible geometry: every scope inside the box, the whole cube in front of it.
  const auto setups = MakeCameraSetups(*this);
  const Eigen::Vector3d c = V3(workspace.cube_center_mm);
  const double h = 0.5 * workspace.cube_size_mm;
  for (size_t i = 0; i < setups.size(); ++i) {
    const Eigen::Matrix3d Rt = setups[i].cam_from_world_R.transpose();
    const Eigen::Vector3d pos = -Rt * setups[i].cam_from_world_t;
    const std::string name = "scopes[" + std::to_string(i) + "]";
    if (pos.z() <= 0 || pos.z() >= workspace.lid_height_mm || std::abs(pos.x()) >= 0.5 * workspace.floor_size_mm[0] ||
        std::abs(pos.y()) >= 0.5 * workspace.floor_size_mm[1])
      throw InputError(name + ": the scope sits outside the box (at " + std::to_string(pos.x()) + ", " +
                       std::to_string(pos.y()) + ", " + std::to_string(pos.z()) +
                       " mm); lower distance_mm or elevation_deg");
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d corner = c + h * Eigen::Vector3d(k & 1 ? 1 : -1, k & 2 ? 1 : -1, k & 4 ? 1 : -1);
      if (setups[i].ToCam(corner).z() < 10.0)
        throw InputError(name + ": part of the tip cube is behind the scope or closer than 10 mm to it; increase "
                         "distance_mm or shrink workspace.cube_size_mm");
    }
    if (setups[i].model.width() != image_width || setups[i].model.height() != image_height)
      throw InputError(name + ": calibration size " + std::to_string(setups[i].model.width()) + "x" +
                       std::to_string(setups[i].model.height()) + " differs from image_width x image_height");
  }
}

ToolPose ToolPoseInCam(const CameraSetup& cam, const ToolStateWorld& s) {
  ToolPose p;
  p.tip_in_cam_mm = cam.ToCam(s.tip_mm);
  p.axis_in_cam = cam.cam_from_world_R * s.axis;
  p.x_in_cam = cam.cam_from_world_R * s.x_axis;
  p.jaw_opening_deg = s.jaw_opening_deg;
  return p;
}

std::vector<CameraSetup> MakeCameraSetups(const GeneratorOptions& o) {
  std::vector<CameraSetup> out;
  const Eigen::Vector3d centre = V3(o.workspace.cube_center_mm);
  for (size_t i = 0; i < o.scopes.size(); ++i) {
    const ScopeOptions& s = o.scopes[i];
    CameraSetup cam;
    if (!s.calibration_file.empty()) {
      cam.model = CameraModel::Load(s.calibration_file);
    } else {
      if (!(s.hfov_deg > 10 && s.hfov_deg < 170))
        throw InputError("scopes[" + std::to_string(i) + "].hfov_deg must be within (10, 170)");
      const CameraModel pin = CameraModel::FromHorizontalFov(o.image_width, o.image_height, s.hfov_deg);
      cam.model = CameraModel(o.image_width, o.image_height, pin.fx(), pin.fy(), pin.cx(), pin.cy(), s.distortion);
      cam.model.Check();
    }
    const double az = s.azimuth_deg * M_PI / 180, el = s.elevation_deg * M_PI / 180;
    const Eigen::Vector3d target = centre + V3(s.look_at_offset_mm);
    const Eigen::Vector3d pos =
        target + s.distance_mm * Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
    LookAt(pos, target, s.roll_deg, &cam.cam_from_world_R, &cam.cam_from_world_t);
    Rng rng(MixSeed(o.seed, 0xC1C1E, i));
    if (rng.Chance(s.circular_field_probability)) {
      cam.field.enabled = true;
      cam.field.center_u_px = cam.model.cx() + rng.Uniform(-8, 8);
      cam.field.center_v_px = cam.model.cy() + rng.Uniform(-8, 8);
      cam.field.radius_px = s.circular_field_radius * 0.5 * o.image_width * rng.Uniform(0.97, 1.03);
    }
    out.push_back(cam);
  }
  return out;
}

GroundTruthRow MakeGroundTruth(const CameraSetup& cam, const ToolPose& pose, bool tool_present, double r,
                               double spacing, const cv::Mat& labels) {
  GroundTruthRow row;
  row.tip_in_cam_mm = pose.tip_in_cam_mm;
  row.axis_in_cam = pose.axis_in_cam.normalized();
  row.jaw_opening_deg = pose.jaw_opening_deg;
  if (!tool_present) return row;
  const Eigen::Vector3d& T = pose.tip_in_cam_mm;
  const Eigen::Vector3d a = row.axis_in_cam;
  auto point_present = [&](const Eigen::Vector3d& P, cv::Point2d* px) {
    if (P.z() < 1.0) return false;
    *px = cam.model.Project(P);
    // Projection of points far outside the field of view is meaningless
    // under distortion: demand the round trip to hold.
    if (!cam.InField(*px)) return false;
    if (cam.model.HasDistortion()) {
      const Eigen::Vector3d ray = cam.model.BackProject(*px);
      if ((ray - P.normalized()).norm() > 1e-6) return false;
    }
    if (labels.empty()) return true;
    const int u = cvRound(px->x), v = cvRound(px->y);
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int x = std::clamp(u + dx, 0, labels.cols - 1), y = std::clamp(v + dy, 0, labels.rows - 1);
        if (labels.at<uint8_t>(y, x) != 0) return true;
      }
    return false;
  };
  for (int k = 0; k < 5; ++k) {
    cv::Point2d px;
    row.points[k].present = point_present(T + (k * spacing) * a, &px);
    if (row.points[k].present) {  // an absent point is (0, 0), never a guess
      row.points[k].u_px = px.x;
      row.points[k].v_px = px.y;
    }
  }
  row.visible = row.points[0].present;
  const auto edges = ShaftTangentEdges(pose, r);
  const Eigen::Vector3d far = T + 4 * spacing * a;
  if (edges && T.z() > 1.0 && far.z() > 1.0) {
    const cv::Point2d m0 = cam.model.Project(T), m1 = cam.model.Project(far);
    const cv::Point2d d = m1 - m0;
    const cv::Point2d left_normal(d.y, -d.x);  // viewer's left of tip -> handle
    EdgeLine2d lines[2];
    double side[2];
    for (int i = 0; i < 2; ++i) {
      const Eigen::Vector3d p0 = (*edges)[i].point_at_tip_mm, p1 = p0 + 4 * spacing * a;
      const cv::Point2d q0 = cam.model.Project(p0), q1 = cam.model.Project(p1);
      lines[i] = {q0.x, q0.y, q1.x, q1.y};
      side[i] = (0.5 * (q0 + q1) - 0.5 * (m0 + m1)).dot(left_normal);
    }
    const int left = side[0] > side[1] ? 0 : 1;
    row.edge_left = lines[left];
    row.edge_right = lines[1 - left];
    row.edges_valid = std::hypot(d.x, d.y) > 1.0;
  }
  return row;
}

GenerateReport GenerateDataset(const GeneratorOptions& o, const std::string& out_dir, bool overwrite,
                               bool show_progress, const std::atomic<bool>* cancel) {
  o.Check();
  const auto t_start = std::chrono::steady_clock::now();
  std::error_code ec;
  if (fs::exists(out_dir)) {
    if (!fs::is_directory(out_dir)) throw InputError("output '" + out_dir + "' exists and is not a folder");
    if (!fs::is_empty(out_dir) && !overwrite)
      throw InputError("output folder '" + out_dir + "' is not empty; choose another or pass --overwrite");
    // A dataset being replaced must never look complete half way.
    fs::remove(fs::path(out_dir) / "manifest.json", ec);
  }
  fs::create_directories(out_dir, ec);
  if (ec) throw InputError("cannot create output folder '" + out_dir + "': " + ec.message());

  const std::vector<CameraSetup> cams = MakeCameraSetups(o);
  const int n_cams = static_cast<int>(cams.size());
  const ToolGeometry tool(o.tool);
  std::vector<std::unique_ptr<SceneRenderer>> renderers;
  Json camera_files = Json::array();
  for (int c = 0; c < n_cams; ++c) {
    fs::create_directories(fs::path(out_dir) / "cameras");
    for (const char* d : {"images", "masks", "labels"}) {
      if ((std::string(d) == "masks" && !o.output.write_masks) || (std::string(d) == "labels" && !o.output.write_yolo))
        continue;
      fs::create_directories(fs::path(out_dir) / d / ("cam" + std::to_string(c)));
    }
    const std::string cam_file = "cameras/cam" + std::to_string(c) + ".yaml";
    cams[c].model.Save((fs::path(out_dir) / cam_file).string());
    camera_files.push_back(cam_file);
    renderers.push_back(std::make_unique<SceneRenderer>(cams[c], tool, o.render));
  }
  std::vector<std::string> user_images;
  if (!o.appearance.background_dir.empty()) user_images = ListImages(o.appearance.background_dir);

  std::vector<cv::VideoWriter> videos(n_cams);
  if (o.output.write_video) {
    fs::create_directories(fs::path(out_dir) / "video");
    for (int c = 0; c < n_cams; ++c) {
      const std::string vp = (fs::path(out_dir) / "video" / ("cam" + std::to_string(c) + ".mp4")).string();
      videos[c].open(vp, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), o.fps, cv::Size(o.image_width, o.image_height));
      if (!videos[c].isOpened()) throw InputError("cannot open video writer for '" + vp + "' (OpenCV built without FFmpeg?)");
    }
  }

  std::vector<std::string> rows(static_cast<size_t>(o.frames) * n_cams);
  Progress progress("generate", static_cast<int64_t>(o.frames) * n_cams, show_progress);
  const Eigen::Vector2d floor_size(o.workspace.floor_size_mm[0], o.workspace.floor_size_mm[1]);
  const Eigen::Vector2d phantom_centre(o.workspace.cube_center_mm[0], o.workspace.cube_center_mm[1]);
  const std::string ext = o.output.image_format;
  const std::vector<int> jpeg_params = {cv::IMWRITE_JPEG_QUALITY, o.output.jpeg_quality};
  std::future<void> pending;  // encoding of the previous image overlaps rendering of the next
  GenerateReport report;
  const int n_seq = (o.frames + o.sequence_frames - 1) / o.sequence_frames;
  bool stopped = false;
  int done = 0;
  Json instruments = Json::array();
  Json lights = Json::array();
  for (int s = 0; s < n_seq && !stopped; ++s) {
    Rng rng(MixSeed(o.seed, 0x5E9, s));
    const int nb = static_cast<int>(o.appearance.backgrounds.size()), np = static_cast<int>(o.appearance.paths.size());
    const int path_pick = rng.Int(np), bg_pick = rng.Int(nb);
    const bool grid = o.appearance.schedule == "grid";
    const std::string path_name = o.appearance.paths[grid ? (s / nb) % np : path_pick];
    const std::string bg_name = o.appearance.backgrounds[grid ? s % nb : bg_pick];
    const BackgroundKind bg_kind = *ParseBackgroundName(bg_name);
    const FloorTexture tex = MakeFloorTexture(bg_kind == BackgroundKind::kUserImage ? BackgroundKind::kPlainScreen : bg_kind,
                                              floor_size, phantom_centre, rng.Next());
    cv::Mat user;
    if (bg_kind == BackgroundKind::kUserImage) {
      const std::string& file = user_images[rng.Int(static_cast<int>(user_images.size()))];
      user = cv::imread(file, cv::IMREAD_COLOR);
      if (user.empty()) throw InputError("cannot read background image '" + file + "'");
    }
    if (o.appearance.light_offset_jitter_mm > 0) {
      // Its own stream: the poses, backgrounds and looks stay those of the
      // same seed without the jitter.
      Rng light_rng(MixSeed(o.seed, 0x11C7, s));
      const double radius_mm = o.appearance.light_offset_jitter_mm * std::sqrt(light_rng.Uniform(0, 1));
      const double phi = light_rng.Uniform(0, 2 * M_PI);
      const std::array<double, 3> light = {o.render.light_offset_mm[0] + radius_mm * std::cos(phi),
                                           o.render.light_offset_mm[1] + radius_mm * std::sin(phi),
                                           o.render.light_offset_mm[2]};
      for (auto& r : renderers) r->SetLightOffset(light);
      lights.push_back({{"sequence", s}, {"light_offset_mm", light}});
    }
    for (auto& r : renderers) r->SetBackground(tex, user);
    const bool tool_present = !rng.Chance(o.appearance.tool_absent_probability);
    ToolAppearance look;
    const float shaft_grey = static_cast<float>(rng.Uniform(0.006, 0.02));
    look.shaft_albedo = cv::Vec3f(shaft_grey * static_cast<float>(rng.Uniform(1.0, 1.25)), shaft_grey,
                                  shaft_grey * static_cast<float>(rng.Uniform(0.9, 1.05)));
    look.shaft_specular = static_cast<float>(rng.Uniform(0.15, 0.45));
    const float metal = static_cast<float>(rng.Uniform(0.3, 0.55));
    look.metal_albedo = cv::Vec3f(metal, metal, metal * static_cast<float>(rng.Uniform(0.95, 1.08)));
    if (o.appearance.instrument_variety > 0) {
      const ToolGeometryOptions drawn = DrawInstrument(o, s, &look);
      for (auto& r : renderers) r->SetTool(ToolGeometry(drawn));
      // What each sequence's instrument was, for analyses by instrument.
      instruments.push_back({{"sequence", s}, {"jaw_length_mm", drawn.jaw_length_mm},
                             {"clevis_length_mm", drawn.clevis_length_mm}, {"ring_length_mm", drawn.ring_length_mm},
                             {"ring_radius_ratio", drawn.ring_radius_ratio},
                             {"clevis_radius_ratio", drawn.clevis_radius_ratio},
                             {"shaft_albedo_bgr", {look.shaft_albedo[0], look.shaft_albedo[1], look.shaft_albedo[2]}},
                             {"shaft_specular", look.shaft_specular}, {"shaft_shininess", look.shaft_shininess},
                             {"metal_albedo_bgr", {look.metal_albedo[0], look.metal_albedo[1], look.metal_albedo[2]}},
                             {"metal_specular", look.metal_specular}});
    }
    const double base_gain = std::exp(o.appearance.exposure_jitter * rng.Normal());
    const double drift_phase = rng.Uniform(0, 2 * M_PI), drift_period = rng.Uniform(3, 8);
    const int f0 = s * o.sequence_frames, f1 = std::min(o.frames, f0 + o.sequence_frames);
    const ToolMotion motion = ToolMotion::Create(*ParsePathName(path_name), o.workspace, o.motion,
                                                 o.tool.max_jaw_opening_deg, (f1 - f0) / o.fps, rng.Next());
    for (int f = f0; f < f1 && !stopped; ++f) {
      const double t = (f - f0) / o.fps;
      const ToolStateWorld mid = motion.At(t);
      const ToolStateWorld t0 = motion.At(t - 0.5 * o.render.exposure_time_s);
      const ToolStateWorld t1 = motion.At(t + 0.5 * o.render.exposure_time_s);
      for (int c = 0; c < n_cams; ++c) {
        if (cancel && cancel->load()) {
          stopped = true;
          break;
        }
        FrameRequest req;
        req.tool_present = tool_present;
        req.pose = ToolPoseInCam(cams[c], mid);
        req.pose_exposure_start = ToolPoseInCam(cams[c], t0);
        req.pose_exposure_end = ToolPoseInCam(cams[c], t1);
        req.gain = base_gain * (1 + o.appearance.exposure_drift * std::sin(2 * M_PI * t / drift_period + drift_phase));
        req.noise_seed = MixSeed(o.seed, 0x401E, f, c);
        RenderedFrame img = renderers[c]->Render(req, look);
        GroundTruthRow row = MakeGroundTruth(cams[c], req.pose, tool_present, o.tool.shaft_radius_mm,
                                             o.output.point_spacing_mm, img.labels);
        row.frame = f;
        row.camera = c;
        row.sequence = s;
        row.time_s = f / o.fps;
        row.image = FramePath("images", c, f, ext.c_str());
        row.mask = o.output.write_masks ? FramePath("masks", c, f, "png") : "";
        row.incision_in_cam_mm = cams[c].ToCam(V3(o.workspace.incision_mm));
        const Eigen::Vector3d x0 = req.pose.axis_in_cam.cross(cams[c].cam_from_world_R * Eigen::Vector3d::UnitZ());
        row.roll_deg = x0.norm() > 1e-9 ? std::atan2(req.pose.x_in_cam.dot(req.pose.axis_in_cam.cross(x0.normalized())),
                                                     req.pose.x_in_cam.dot(x0.normalized())) * 180 / M_PI
                                        : 0.0;
        row.background = bg_name;
        row.path = path_name;
        rows[static_cast<size_t>(f) * n_cams + c] = FormatGroundTruthRow(row);
        std::string yolo = o.output.write_yolo
                               ? FormatYolo(MakeYoloBoxes(row, o.image_width, o.image_height, o.output.yolo_margin_px))
                               : std::string();
        if (pending.valid()) pending.get();
        if (o.output.write_video) videos[c].write(img.bgr);
        const fs::path base(out_dir);
        pending = std::async(std::launch::async, [=, img = std::move(img), yolo = std::move(yolo)]() {
          const std::string ip = (base / row.image).string();
          const bool ok = ext == "jpg" ? cv::imwrite(ip, img.bgr, jpeg_params) : cv::imwrite(ip, img.bgr);
          if (!ok) throw InputError("cannot write image '" + ip + "' (disk full or not writable?)");
          if (!row.mask.empty() && !cv::imwrite((base / row.mask).string(), img.labels, {cv::IMWRITE_PNG_COMPRESSION, 1}))
            throw InputError("cannot write mask '" + (base / row.mask).string() + "'");
          // Frames without a visible point get an empty label file: a YOLO negative.
          if (o.output.write_yolo) std::ofstream(base / FramePath("labels", c, f, "txt")) << yolo;
        });
        ++done;
        progress.Update(done);
      }
    }
  }
  if (pending.valid()) pending.get();
  progress.Finish();
  for (auto& v : videos) v.release();
  report.images = done;
  report.frames = done / n_cams;
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  report.images_per_s = done / std::max(report.seconds, 1e-9);
  if (stopped) return report;

  std::string csv = GroundTruthCsvHeader();
  for (const auto& r : rows) csv += r;
  WriteFileAtomically((fs::path(out_dir) / "ground_truth.csv").string(), csv);
  std::string yolo_yaml = "# YOLO data file: classes are the five shaft points, point 1 at the tip.\n"
                          "path: .\ntrain: images\nval: images\nnc: 5\nnames: [\"p1\", \"p2\", \"p3\", \"p4\", \"p5\"]\n";
  WriteFileAtomically((fs::path(out_dir) / "dataset.yaml").string(), yolo_yaml);
  Json manifest;
  manifest["format"] = "lapose-dataset";
  manifest["format_version"] = 1;
  manifest["generator"] = "lapose generate";
  manifest["generator_version"] = LAPOSE_VERSION;
  manifest["seed"] = o.seed;
  manifest["frames"] = o.frames;
  manifest["images"] = done;
  manifest["cameras"] = camera_files;
  manifest["point_spacing_mm"] = o.output.point_spacing_mm;
  manifest["shaft_radius_mm"] = o.tool.shaft_radius_mm;
  manifest["classes"] = {"p1", "p2", "p3", "p4", "p5"};
  manifest["mask_labels"] = {{"0", "background"}, {"1", "shaft"}, {"2", "head"}};
  manifest["options"] = o.ToJson();
  if (o.appearance.instrument_variety > 0) manifest["instruments"] = instruments;
  if (o.appearance.light_offset_jitter_mm > 0) manifest["lights"] = lights;
  manifest["complete"] = true;
  WriteFileAtomically((fs::path(out_dir) / "manifest.json").string(), manifest.dump(2) + "\n");
  report.complete = true;
  for (const auto& e : fs::recursive_directory_iterator(out_dir))
    if (e.is_regular_file()) report.bytes += e.file_size();
  return report;
}

}  // namespace lapose
