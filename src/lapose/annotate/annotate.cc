#include "lapose/annotate/annotate.h"

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>

#include "lapose/dataset/dataset.h"
#include "lapose/synth/background.h"
#include "lapose/synth/generator.h"
#include "lapose/util/error.h"

namespace lapose {
namespace fs = std::filesystem;

void AnnotateOptions::Check() const {
  if (input.empty() || poses_csv.empty() || camera_yaml.empty() || out_dir.empty())
    throw InputError("annotate needs --input, --poses, --camera and --out");
  if (!(shaft_radius_mm > 0) || !(point_spacing_mm > 0)) throw InputError("annotate: radius and spacing must be positive");
}

std::map<int, ToolPose> ReadPoseCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError("cannot open pose CSV '" + path + "'");
  std::string line;
  if (!std::getline(in, line)) throw InputError("pose CSV '" + path + "' is empty");
  std::vector<std::string> cols;
  {
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) {
      c.erase(std::remove_if(c.begin(), c.end(), ::isspace), c.end());
      cols.push_back(c);
    }
  }
  std::map<std::string, int> idx;
  for (size_t i = 0; i < cols.size(); ++i) idx[cols[i]] = static_cast<int>(i);
  for (const char* need : {"frame", "tip_x_mm", "tip_y_mm", "tip_z_mm", "axis_x", "axis_y", "axis_z"})
    if (!idx.count(need))
      throw InputError("pose CSV '" + path + "' lacks the column '" + need +
                       "' (need frame, tip_x_mm, tip_y_mm, tip_z_mm, axis_x, axis_y, axis_z)");
  std::map<int, ToolPose> poses;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    std::vector<std::string> f;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) f.push_back(c);
    if (f.size() < cols.size())
      throw InputError("pose CSV '" + path + "' line " + std::to_string(line_no) + ": too few fields");
    try {
      auto get = [&](const char* k) { return std::stod(f[idx[k]]); };
      ToolPose p;
      const int frame = static_cast<int>(get("frame"));
      p.tip_in_cam_mm = {get("tip_x_mm"), get("tip_y_mm"), get("tip_z_mm")};
      Eigen::Vector3d a(get("axis_x"), get("axis_y"), get("axis_z"));
      if (!(a.norm() > 1e-9) || !p.tip_in_cam_mm.allFinite())
        throw InputError("pose CSV '" + path + "' line " + std::to_string(line_no) + ": zero axis or non-finite tip");
      p.axis_in_cam = a.normalized();
      p.jaw_opening_deg = idx.count("jaw_opening_deg") ? get("jaw_opening_deg") : 0.0;
      if (poses.count(frame))
        throw InputError("pose CSV '" + path + "' line " + std::to_string(line_no) + ": frame " + std::to_string(frame) + " repeated");
      poses[frame] = p;
    } catch (const std::invalid_argument&) {
      throw InputError("pose CSV '" + path + "' line " + std::to_string(line_no) + ": a field is not a number");
    }
  }
  return poses;
}

AnnotateReport Annotate(const AnnotateOptions& o) {
  o.Check();
  const CameraModel model = CameraModel::Load(o.camera_yaml);
  const auto poses = ReadPoseCsv(o.poses_csv);
  if (fs::exists(o.out_dir) && !fs::is_empty(o.out_dir) && !o.overwrite)
    throw InputError("output folder '" + o.out_dir + "' is not empty; choose another or pass --overwrite");
  fs::remove(fs::path(o.out_dir) / "manifest.json");
  for (const char* d : {"images/cam0", "labels/cam0", "cameras"}) fs::create_directories(fs::path(o.out_dir) / d);
  model.Save((fs::path(o.out_dir) / "cameras/cam0.yaml").string());
  CameraSetup cam;
  cam.model = model;

  // Frames: from a folder (sorted, index = position) or a video.
  std::vector<std::string> files;
  cv::VideoCapture cap;
  if (fs::is_directory(o.input)) {
    files = ListImages(o.input);
  } else {
    if (!cap.open(o.input)) throw InputError("cannot open '" + o.input + "' as a video or image folder");
  }
  AnnotateReport rep;
  std::string csv = GroundTruthCsvHeader();
  for (int i = 0;; ++i) {
    cv::Mat frame;
    if (!files.empty()) {
      if (i >= static_cast<int>(files.size())) break;
      frame = cv::imread(files[i], cv::IMREAD_COLOR);
      if (frame.empty()) throw InputError("cannot read frame '" + files[i] + "'");
    } else if (!cap.read(frame)) {
      break;
    }
    ++rep.frames_read;
    if (frame.cols != model.width() || frame.rows != model.height())
      throw InputError("frame " + std::to_string(i) + " is " + std::to_string(frame.cols) + "x" + std::to_string(frame.rows) +
                       " but the calibration is for " + std::to_string(model.width()) + "x" + std::to_string(model.height()));
    const auto it = poses.find(i);
    if (it == poses.end()) {
      ++rep.frames_without_pose;
      continue;
    }
    GroundTruthRow row = MakeGroundTruth(cam, it->second, true, o.shaft_radius_mm, o.point_spacing_mm, cv::Mat());
    row.frame = i;
    char name[64];
    std::snprintf(name, sizeof(name), "images/cam0/%06d.png", i);
    row.image = name;
    row.background = "real";
    row.path = "real";
    if (!cv::imwrite((fs::path(o.out_dir) / row.image).string(), frame))
      throw InputError("cannot write '" + row.image + "'");
    std::snprintf(name, sizeof(name), "labels/cam0/%06d.txt", i);
    std::ofstream(fs::path(o.out_dir) / name) << FormatYolo(MakeYoloBoxes(row, model.width(), model.height(), o.yolo_margin_px));
    csv += FormatGroundTruthRow(row);
    ++rep.frames_labelled;
  }
  if (rep.frames_labelled == 0)
    throw InputError("no frame of '" + o.input + "' has a pose in '" + o.poses_csv + "' (frame numbers start at 0)");
  WriteFileAtomically((fs::path(o.out_dir) / "ground_truth.csv").string(), csv);
  Json m;
  m["format"] = "lapose-dataset";
  m["format_version"] = 1;
  m["generator"] = "lapose annotate";
  m["generator_version"] = LAPOSE_VERSION;
  m["cameras"] = {"cameras/cam0.yaml"};
  m["point_spacing_mm"] = o.point_spacing_mm;
  m["shaft_radius_mm"] = o.shaft_radius_mm;
  m["classes"] = {"p1", "p2", "p3", "p4", "p5"};
  m["options"] = {{"input", o.input}, {"poses_csv", o.poses_csv}, {"camera_yaml", o.camera_yaml},
                  {"yolo_margin_px", o.yolo_margin_px}};
  m["frames"] = rep.frames_labelled;
  m["images"] = rep.frames_labelled;
  m["complete"] = true;
  WriteFileAtomically((fs::path(o.out_dir) / "manifest.json").string(), m.dump(2) + "\n");
  return rep;
}

}  // namespace lapose
