// The lapose dataset format: writer helpers and a reader (docs/dataset-format.md).
//
//   DIR/manifest.json          generator/annotator version, seed, all options,
//                              counts; written last, so a dataset without it is
//                              incomplete (interrupted) and is refused
//   DIR/ground_truth.csv       one row per (frame, camera), columns below
//   DIR/cameras/camK.yaml      OpenCV calibration YAML per scope
//   DIR/images/camK/NNNNNN.jpg frames (or .png)
//   DIR/masks/camK/NNNNNN.png  labels: 0 background, 1 shaft, 2 metallic head
//   DIR/labels/camK/NNNNNN.txt YOLO boxes, classes 0..4 = points 1..5
//   DIR/dataset.yaml           YOLO data file (class names)
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <string>
#include <vector>

#include "lapose/camera/camera.h"
#include "lapose/util/config.h"

namespace lapose {

struct ShaftPoint2d {
  double u_px = 0, v_px = 0;
  bool present = false;
};

// An image line through two pixels (distorted image; with lens distortion the
// true edge is slightly curved and these are its points at the tip and at the
// fifth shaft point).
struct EdgeLine2d {
  double u0_px = 0, v0_px = 0, u1_px = 0, v1_px = 0;
};

struct GroundTruthRow {
  int frame = 0;
  int camera = 0;
  int sequence = 0;
  double time_s = 0;
  std::string image;  // relative to the dataset folder
  std::string mask;   // relative; empty when masks were not written
  bool visible = false;  // the tip projects inside the image (and image circle)
  Eigen::Vector3d tip_in_cam_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_in_cam = Eigen::Vector3d::UnitZ();
  double jaw_opening_deg = 0;
  double roll_deg = 0;
  std::array<ShaftPoint2d, 5> points;
  bool edges_valid = false;
  EdgeLine2d edge_left, edge_right;  // left = viewer's left looking from tip to handle
  Eigen::Vector3d incision_in_cam_mm = Eigen::Vector3d::Zero();
  std::string background;
  std::string path;
  bool JawOpen() const { return jaw_opening_deg > 5.0; }
  int NumPointsPresent() const;
};

std::string GroundTruthCsvHeader();
std::string FormatGroundTruthRow(const GroundTruthRow& row);
// Throws InputError naming the file and line on a malformed row.
std::vector<GroundTruthRow> ReadGroundTruthCsv(const std::string& path);

// YOLO box (normalised centre and size) for class `cls` (point cls+1).
struct YoloBox {
  int cls = 0;
  double cx = 0, cy = 0, w = 0, h = 0;
};
// One box per present point, centred on it and reaching the tip by
// `margin_px` beyond it (so each box holds part of the metallic head, as in the
// reference paper); clipped symmetrically to the image.
std::vector<YoloBox> MakeYoloBoxes(const GroundTruthRow& row, int width, int height, double margin_px);
std::string FormatYolo(const std::vector<YoloBox>& boxes);
std::vector<YoloBox> ReadYolo(const std::string& path);

// A complete dataset on disk.
class Dataset {
 public:
  // Throws InputError if the folder, its manifest or its ground truth is
  // missing or malformed, or if the manifest says it is incomplete.
  static Dataset Open(const std::string& dir);
  const std::string& dir() const { return dir_; }
  const Json& manifest() const { return manifest_; }
  const std::vector<CameraModel>& cameras() const { return cameras_; }
  const std::vector<GroundTruthRow>& rows() const { return rows_; }
  double point_spacing_mm() const;

 private:
  std::string dir_;
  Json manifest_;
  std::vector<CameraModel> cameras_;
  std::vector<GroundTruthRow> rows_;
};

// Writes `text` to `path` through a temporary file and a rename, so readers
// never see half a file.
void WriteFileAtomically(const std::string& path, const std::string& text);

}  // namespace lapose
