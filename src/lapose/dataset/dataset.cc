#include "lapose/dataset/dataset.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "lapose/util/csv.h"
#include "lapose/util/error.h"

namespace lapose {
namespace {

std::string Num(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

const char* kColumns[] = {
    "frame", "camera", "sequence", "time_s", "image", "mask", "visible", "tip_x_mm", "tip_y_mm", "tip_z_mm",
    "axis_x", "axis_y", "axis_z", "jaw_opening_deg", "jaw_open", "roll_deg",
    "p1_u", "p1_v", "p1_present", "p2_u", "p2_v", "p2_present", "p3_u", "p3_v", "p3_present",
    "p4_u", "p4_v", "p4_present", "p5_u", "p5_v", "p5_present", "edges_valid",
    "left_u0", "left_v0", "left_u1", "left_v1", "right_u0", "right_v0", "right_u1", "right_v1",
    "incision_x_mm", "incision_y_mm", "incision_z_mm", "background", "path"};
constexpr size_t kNumColumns = sizeof(kColumns) / sizeof(kColumns[0]);

}  // namespace

int GroundTruthRow::NumPointsPresent() const {
  int n = 0;
  for (const auto& p : points) n += p.present;
  return n;
}

std::string GroundTruthCsvHeader() {
  std::string s;
  for (size_t i = 0; i < kNumColumns; ++i) s += (i ? "," : "") + std::string(kColumns[i]);
  return s + "\n";
}

std::string FormatGroundTruthRow(const GroundTruthRow& r) {
  std::ostringstream os;
  os << r.frame << ',' << r.camera << ',' << r.sequence << ',' << Num(r.time_s, 6) << ',' << r.image << ',' << r.mask
     << ',' << int(r.visible);
  for (int i = 0; i < 3; ++i) os << ',' << Num(r.tip_in_cam_mm[i], 6);
  for (int i = 0; i < 3; ++i) os << ',' << Num(r.axis_in_cam[i], 9);
  os << ',' << Num(r.jaw_opening_deg, 3) << ',' << int(r.JawOpen()) << ',' << Num(r.roll_deg, 3);
  for (const auto& p : r.points) os << ',' << Num(p.u_px, 4) << ',' << Num(p.v_px, 4) << ',' << int(p.present);
  os << ',' << int(r.edges_valid);
  for (const EdgeLine2d* e : {&r.edge_left, &r.edge_right})
    os << ',' << Num(e->u0_px, 4) << ',' << Num(e->v0_px, 4) << ',' << Num(e->u1_px, 4) << ',' << Num(e->v1_px, 4);
  for (int i = 0; i < 3; ++i) os << ',' << Num(r.incision_in_cam_mm[i], 6);
  os << ',' << r.background << ',' << r.path << '\n';
  return os.str();
}

std::vector<GroundTruthRow> ReadGroundTruthCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError("cannot open ground truth '" + path + "'");
  std::string line;
  if (!std::getline(in, line)) throw InputError("ground truth '" + path + "' is empty");
  const auto header = SplitCsvLine(line);
  if (header.size() != kNumColumns || header[0] != "frame")
    throw InputError("ground truth '" + path + "': unexpected header (expected " + std::to_string(kNumColumns) +
                     " columns starting with 'frame'); was it written by another lapose version?");
  std::vector<GroundTruthRow> rows;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty()) continue;
    const auto f = SplitCsvLine(line);
    if (f.size() != kNumColumns)
      throw InputError("ground truth '" + path + "' line " + std::to_string(line_no) + ": " + std::to_string(f.size()) +
                       " fields, expected " + std::to_string(kNumColumns));
    try {
      GroundTruthRow r;
      size_t i = 0;
      auto d = [&]() { return std::stod(f[i++]); };
      auto n = [&]() { return std::stoi(f[i++]); };
      r.frame = n();
      r.camera = n();
      r.sequence = n();
      r.time_s = d();
      r.image = f[i++];
      r.mask = f[i++];
      r.visible = n() != 0;
      for (int k = 0; k < 3; ++k) r.tip_in_cam_mm[k] = d();
      for (int k = 0; k < 3; ++k) r.axis_in_cam[k] = d();
      r.jaw_opening_deg = d();
      ++i;  // jaw_open is derived
      r.roll_deg = d();
      for (auto& p : r.points) {
        p.u_px = d();
        p.v_px = d();
        p.present = n() != 0;
      }
      r.edges_valid = n() != 0;
      for (EdgeLine2d* e : {&r.edge_left, &r.edge_right}) {
        e->u0_px = d();
        e->v0_px = d();
        e->u1_px = d();
        e->v1_px = d();
      }
      for (int k = 0; k < 3; ++k) r.incision_in_cam_mm[k] = d();
      r.background = f[i++];
      r.path = f[i++];
      rows.push_back(std::move(r));
    } catch (const std::exception&) {
      throw InputError("ground truth '" + path + "' line " + std::to_string(line_no) + ": a field is not a number");
    }
  }
  return rows;
}

std::vector<YoloBox> MakeYoloBoxes(const GroundTruthRow& row, int W, int H, double margin_px) {
  std::vector<YoloBox> out;
  const auto& p1 = row.points[0];
  for (int k = 0; k < 5; ++k) {
    const auto& p = row.points[k];
    if (!p.present) continue;
    double hx = margin_px, hy = margin_px;
    if (p1.present) {
      hx += std::abs(p.u_px - p1.u_px);
      hy += std::abs(p.v_px - p1.v_px);
    }
    // Keep the centre on the point: shrink the box symmetrically into the image.
    hx = std::min({hx, p.u_px + 0.5, W - 0.5 - p.u_px});
    hy = std::min({hy, p.v_px + 0.5, H - 0.5 - p.v_px});
    if (hx <= 0 || hy <= 0) continue;
    out.push_back({k, (p.u_px + 0.5) / W, (p.v_px + 0.5) / H, 2 * hx / W, 2 * hy / H});
  }
  return out;
}

std::string FormatYolo(const std::vector<YoloBox>& boxes) {
  std::string s;
  for (const auto& b : boxes)
    s += std::to_string(b.cls) + " " + Num(b.cx, 6) + " " + Num(b.cy, 6) + " " + Num(b.w, 6) + " " + Num(b.h, 6) + "\n";
  return s;
}

std::vector<YoloBox> ReadYolo(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError("cannot open YOLO label file '" + path + "'");
  std::vector<YoloBox> out;
  YoloBox b;
  while (in >> b.cls >> b.cx >> b.cy >> b.w >> b.h) out.push_back(b);
  if (!in.eof()) throw InputError("YOLO label file '" + path + "' is malformed");
  return out;
}

void WriteFileAtomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw InputError("cannot write '" + tmp + "': check the folder exists and is writable");
    out << text;
    if (!out) throw InputError("write to '" + tmp + "' failed (disk full?)");
  }
  std::filesystem::rename(tmp, path);
}

Dataset Dataset::Open(const std::string& dir) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(dir)) throw InputError("dataset folder '" + dir + "' does not exist");
  const std::string manifest_path = (fs::path(dir) / "manifest.json").string();
  if (!fs::exists(manifest_path))
    throw InputError("dataset '" + dir + "' has no manifest.json: it is incomplete (generation interrupted?) or not a "
                     "lapose dataset; regenerate it with `lapose generate`");
  Dataset ds;
  ds.dir_ = dir;
  try {
    std::ifstream in(manifest_path);
    ds.manifest_ = Json::parse(in);
  } catch (const std::exception& e) {
    throw InputError("dataset '" + dir + "': manifest.json is not valid JSON: " + e.what());
  }
  if (!ds.manifest_.value("complete", false))
    throw InputError("dataset '" + dir + "': manifest.json says the dataset is incomplete");
  if (!ds.manifest_.contains("cameras") || !ds.manifest_["cameras"].is_array() || !ds.manifest_.contains("point_spacing_mm"))
    throw InputError("dataset '" + dir + "': manifest.json lacks 'cameras' or 'point_spacing_mm'");
  for (const auto& c : ds.manifest_.at("cameras")) {
    if (!c.is_string()) throw InputError("dataset '" + dir + "': manifest.json 'cameras' must list file names");
    ds.cameras_.push_back(CameraModel::Load((fs::path(dir) / c.get<std::string>()).string()));
  }
  ds.rows_ = ReadGroundTruthCsv((fs::path(dir) / "ground_truth.csv").string());
  for (const auto& r : ds.rows_)
    if (r.camera < 0 || r.camera >= static_cast<int>(ds.cameras_.size()))
      throw InputError("dataset '" + dir + "': ground truth names camera " + std::to_string(r.camera) +
                       " but the manifest lists " + std::to_string(ds.cameras_.size()));
  return ds;
}

double Dataset::point_spacing_mm() const { return manifest_.at("point_spacing_mm").get<double>(); }

}  // namespace lapose
