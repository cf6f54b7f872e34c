// The instrument's exact geometry: what a ray hits, where its shadow falls, and
// the analytic quantities the ground truth is made of.
//
// Tool frame: origin at the tip (the axis point where the dark shaft ends and
// the metallic head begins), z along the axis toward the handle, x the roll
// reference, y = z × x. The shaft is the cylinder r ≤ shaft_radius_mm,
// 0 ≤ z ≤ shaft_length_mm, capped at z = 0. The head (z < 0) is an insulation
// ring, a clevis with its pin, and two jaws turning about the pin.
//
// The shaft is intersected in closed form (its silhouette is the ground truth
// of the edge and pose modules, so it must be exact). The head is a signed
// distance field traced by sphere tracing: no ground truth depends on its
// exact outline, and jaws are awkward to write as quadrics.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <optional>

namespace lapose {

struct ToolGeometryOptions {
  // Shaft radius (mm): 2.5 for a 5 mm instrument.
  double shaft_radius_mm = 2.5;
  // Shaft length from the tip to the handle (mm).
  double shaft_length_mm = 330.0;
  // Insulation ring at the distal end of the shaft (mm; radius as a fraction of the shaft's).
  double ring_length_mm = 1.6;
  double ring_radius_ratio = 0.92;
  // Clevis (jaw housing) length (mm) and radius ratio.
  double clevis_length_mm = 3.2;
  double clevis_radius_ratio = 0.84;
  // Length of each jaw from the pin to its tip (mm).
  double jaw_length_mm = 11.0;
  // Largest opening angle between the two jaws (deg).
  double max_jaw_opening_deg = 55.0;
  void Check() const;
};

// Pose of the tool in the camera frame (mm; unit vectors).
struct ToolPose {
  Eigen::Vector3d tip_in_cam_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_in_cam = Eigen::Vector3d::UnitZ();  // tip -> handle
  Eigen::Vector3d x_in_cam = Eigen::Vector3d::UnitX();     // roll reference, ⟂ axis
  double jaw_opening_deg = 0.0;
};

enum class ToolPart : uint8_t { kNone = 0, kShaft = 1, kShaftCap = 2, kRing = 3, kClevis = 4, kJaw = 5 };

inline bool IsHead(ToolPart p) { return p == ToolPart::kRing || p == ToolPart::kClevis || p == ToolPart::kJaw; }

struct ToolHit {
  double t = 0.0;  // ray parameter (mm along a unit ray)
  ToolPart part = ToolPart::kNone;
  Eigen::Vector3d normal_in_cam = Eigen::Vector3d::Zero();
  double z_tool_mm = 0.0;  // axial coordinate of the hit (for texture)
};

// One tangent line of the shaft (a generator of the cylinder lying in a plane
// through the camera centre): point on the line at the tip's axial position and
// the common direction (the axis).
struct ShaftEdge3d {
  Eigen::Vector3d point_at_tip_mm;
  Eigen::Vector3d plane_normal;  // unit; n·X = 0 on the plane, n·tip = +r
};

class ToolGeometry {
 public:
  explicit ToolGeometry(const ToolGeometryOptions& options);
  const ToolGeometryOptions& options() const { return o_; }

  // Prepares per-pose constants; call once per pose before Intersect().
  struct Frame {
    Eigen::Matrix3d tool_from_cam;  // rows: x, y, z axes
    Eigen::Vector3d tip;
    Eigen::Vector3d axis;
    Eigen::Vector3d head_center;  // bounding sphere of the head (camera frame)
    double head_radius;
    double jaw_half_rad;
    double jaw_cos, jaw_sin;  // of jaw_half_rad
  };
  Frame MakeFrame(const ToolPose& pose) const;

  // First intersection of the ray origin + t·dir (dir unit, camera frame) with
  // the tool, t in (0, t_max).
  std::optional<ToolHit> Intersect(const Frame& f, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                   double t_max = 1e9) const;
  // Cheap rejection for a ray through the camera centre: false when it passes
  // farther than `margin_mm` from the shaft and misses the head's bounding sphere.
  bool MayHit(const Frame& f, const Eigen::Vector3d& dir, double margin_mm) const;

  // Fraction (0..1) of a spherical light of radius light_radius_mm at `light`
  // that the tool hides from `point` (soft shadow).
  // `extra_margin_mm` widens the occluder (for conservative culling).
  double ShadowCoverage(const Frame& f, const Eigen::Vector3d& point, const Eigen::Vector3d& light,
                        double light_radius_mm, double extra_margin_mm = 0.0) const;

  // Signed distance (mm) from a tool-frame point to the head.
  double HeadDistance(const Eigen::Vector3d& p_tool, double jaw_cos, double jaw_sin, ToolPart* part = nullptr) const;
  double head_length_mm() const { return o_.ring_length_mm + o_.clevis_length_mm + o_.jaw_length_mm; }

 private:
  ToolGeometryOptions o_;
};

// The two planes through the camera centre tangent to the shaft, with
// consistently oriented normals (n·tip = +r). Empty when the camera is inside
// (or on) the cylinder. Index 0 has normal (r/d)e1 + sqrt(1 - r²/d²)e2 with
// e1 = tip⊥/|tip⊥|, e2 = axis × e1 (see shared/design/geometry.md).
std::optional<std::array<ShaftEdge3d, 2>> ShaftTangentEdges(const ToolPose& pose, double radius_mm);

// The junction rim point nearest the camera, T − r·e1: what the dark shaft's
// visible end projects from in a typical view.
Eigen::Vector3d NearRimPoint(const ToolPose& pose, double radius_mm);

// Distance from a point to the tool axis line (mm).
double DistanceToAxis(const ToolPose& pose, const Eigen::Vector3d& point_in_cam);

}  // namespace lapose
