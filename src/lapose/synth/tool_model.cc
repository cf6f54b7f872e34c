#include "lapose/synth/tool_model.h"

#include <algorithm>
#include <cmath>

#include "lapose/util/error.h"

namespace lapose {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

// std::hypot guards against overflow and is several times slower than this;
// the head's distance field calls it millions of times a frame with small values.
inline double Norm2(double a, double b) { return std::sqrt(a * a + b * b); }

// Signed distance to a z-aligned capped cylinder of radius `rad`, z in [z0, z1].
double CappedCylinderZ(const Eigen::Vector3d& p, double rad, double z0, double z1) {
  const double dr = Norm2(p.x(), p.y()) - rad;
  const double zc = 0.5 * (z0 + z1), hz = 0.5 * (z1 - z0);
  const double dz = std::abs(p.z() - zc) - hz;
  const double outside = Norm2(std::max(dr, 0.0), std::max(dz, 0.0));
  return std::min(std::max(dr, dz), 0.0) + outside;
}

double CappedCylinderX(const Eigen::Vector3d& p, double rad, double half_len) {
  const double dr = Norm2(p.y(), p.z()) - rad;
  const double dx = std::abs(p.x()) - half_len;
  return std::min(std::max(dr, dx), 0.0) + Norm2(std::max(dr, 0.0), std::max(dx, 0.0));
}

// Closest points between segments p0-p1 and q0-q1: returns (s, t) in [0,1].
void ClosestSegmentParams(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& q0,
                          const Eigen::Vector3d& q1, double* s, double* t) {
  const Eigen::Vector3d d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  const double c = d1.dot(r), b = d1.dot(d2);
  const double denom = a * e - b * b;
  double sv = denom > 1e-12 ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
  double tv = (b * sv + f) / e;
  if (tv < 0.0) {
    tv = 0.0;
    sv = std::clamp(-c / a, 0.0, 1.0);
  } else if (tv > 1.0) {
    tv = 1.0;
    sv = std::clamp((b - c) / a, 0.0, 1.0);
  }
  *s = sv;
  *t = tv;
}

}  // namespace

void ToolGeometryOptions::Check() const {
  auto positive = [](double v, const char* name) {
    if (!(v > 0) || !std::isfinite(v)) throw InputError(std::string("tool.") + name + " must be positive");
  };
  positive(shaft_radius_mm, "shaft_radius_mm");
  positive(shaft_length_mm, "shaft_length_mm");
  positive(ring_length_mm, "ring_length_mm");
  positive(clevis_length_mm, "clevis_length_mm");
  positive(jaw_length_mm, "jaw_length_mm");
  if (!(ring_radius_ratio > 0 && ring_radius_ratio <= 1.0) || !(clevis_radius_ratio > 0 && clevis_radius_ratio <= 1.0))
    throw InputError("tool: ring_radius_ratio and clevis_radius_ratio must be in (0, 1] (the head is not wider than the shaft)");
  if (!(max_jaw_opening_deg >= 0 && max_jaw_opening_deg <= 120))
    throw InputError("tool.max_jaw_opening_deg must be within [0, 120]");
  if (shaft_length_mm < 10 * shaft_radius_mm) throw InputError("tool.shaft_length_mm is implausibly short");
}

ToolGeometry::ToolGeometry(const ToolGeometryOptions& options) : o_(options) { o_.Check(); }

ToolGeometry::Frame ToolGeometry::MakeFrame(const ToolPose& pose) const {
  Frame f;
  f.axis = pose.axis_in_cam.normalized();
  const Eigen::Vector3d x = (pose.x_in_cam - pose.x_in_cam.dot(f.axis) * f.axis).normalized();
  const Eigen::Vector3d y = f.axis.cross(x);
  f.tool_from_cam.row(0) = x.transpose();
  f.tool_from_cam.row(1) = y.transpose();
  f.tool_from_cam.row(2) = f.axis.transpose();
  f.tip = pose.tip_in_cam_mm;
  const double hl = head_length_mm();
  f.head_center = f.tip - 0.5 * hl * f.axis;
  f.head_radius = 0.5 * hl + o_.shaft_radius_mm + 1.0;
  f.jaw_half_rad = 0.5 * std::clamp(pose.jaw_opening_deg, 0.0, o_.max_jaw_opening_deg) * kDegToRad;
  f.jaw_cos = std::cos(f.jaw_half_rad);
  f.jaw_sin = std::sin(f.jaw_half_rad);
  return f;
}

double ToolGeometry::HeadDistance(const Eigen::Vector3d& p, double jaw_cos, double jaw_sin, ToolPart* part) const {
  const double r = o_.shaft_radius_mm;
  const double z_ring0 = -o_.ring_length_mm;
  const double z_clev0 = z_ring0 - o_.clevis_length_mm;
  double best = CappedCylinderZ(p, r * o_.ring_radius_ratio, z_ring0, 0.0);
  ToolPart best_part = ToolPart::kRing;
  auto take = [&](double d, ToolPart pt) {
    if (d < best) {
      best = d;
      best_part = pt;
    }
  };
  take(CappedCylinderZ(p, r * o_.clevis_radius_ratio, z_clev0, z_ring0), ToolPart::kClevis);
  const double z_pin = z_clev0 + 0.35 * o_.clevis_length_mm;
  take(CappedCylinderX(p - Eigen::Vector3d(0, 0, z_pin), 0.3 * r, r * o_.clevis_radius_ratio * 1.08), ToolPart::kClevis);
  // Jaws: each turns about the pin (tool x axis) by ±half the opening.
  for (int side = -1; side <= 1; side += 2) {
    const double c = jaw_cos, s = side * jaw_sin;
    const Eigen::Vector3d q = p - Eigen::Vector3d(0, 0, z_pin);
    // Rotate into the jaw frame: jaw points along -z, opens toward side*y.
    const double yj = c * q.y() + s * q.z();
    const double zj = -s * q.y() + c * q.z();
    const double w = -zj;  // distance along the jaw from the pin
    const double u = std::clamp(w / o_.jaw_length_mm, 0.0, 1.0);
    double hx = r * (0.80 - 0.42 * u);
    const double hy = r * (0.40 - 0.20 * u);
    // Rounded nose in plan view over the last 15 %.
    if (u > 0.85) hx *= std::sqrt(std::max(1e-3, 1.0 - std::pow((u - 0.85) / 0.15, 2)));
    const double yc = side * hy;
    const double e = Norm2(q.x() / hx, (yj - yc) / hy);
    const double d_cross = (e - 1.0) * std::min(hx, hy);
    const double d_len = std::max(-w - 0.5, w - o_.jaw_length_mm);
    take(std::max(d_cross, d_len), ToolPart::kJaw);
  }
  if (part) *part = best_part;
  return best;
}

bool ToolGeometry::MayHit(const Frame& f, const Eigen::Vector3d& dir, double margin_mm) const {
  // Head: the ray meets its bounding sphere.
  const double b = f.head_center.dot(dir);
  if (b > 0 && f.head_center.squaredNorm() - b * b <= f.head_radius * f.head_radius) return true;
  // Shaft: distance from the ray (through the camera centre) to the axis segment.
  const Eigen::Vector3d p0 = f.tip;
  const Eigen::Vector3d p1 = f.tip + o_.shaft_length_mm * f.axis;
  const Eigen::Vector3d q1 = dir * 5000.0;
  double s, t;
  ClosestSegmentParams(p0, p1, Eigen::Vector3d::Zero(), q1, &s, &t);
  const double dist = ((p0 + s * (p1 - p0)) - t * q1).norm();
  return dist <= o_.shaft_radius_mm + margin_mm;
}

std::optional<ToolHit> ToolGeometry::Intersect(const Frame& f, const Eigen::Vector3d& o, const Eigen::Vector3d& w,
                                               double t_max) const {
  const double r = o_.shaft_radius_mm;
  std::optional<ToolHit> best;
  // Shaft: |(o + t w - T) - ((o + t w - T)·a) a|² = r².
  const Eigen::Vector3d& a = f.axis;
  const Eigen::Vector3d q0 = o - f.tip;
  const Eigen::Vector3d m = w - w.dot(a) * a;
  const Eigen::Vector3d q = q0 - q0.dot(a) * a;
  const double A = m.squaredNorm(), B = m.dot(q), C = q.squaredNorm() - r * r;
  if (A > 1e-18) {
    const double disc = B * B - A * C;
    if (disc >= 0) {
      const double sq = std::sqrt(disc);
      for (double t : {(-B - sq) / A, (-B + sq) / A}) {
        if (t <= 1e-9 || t >= t_max) continue;
        const Eigen::Vector3d x = q0 + t * w;
        const double z = x.dot(a);
        if (z < 0.0 || z > o_.shaft_length_mm) continue;
        ToolHit h;
        h.t = t;
        h.part = ToolPart::kShaft;
        h.normal_in_cam = (x - z * a).normalized();
        h.z_tool_mm = z;
        best = h;
        break;
      }
    }
  }
  // Distal cap of the shaft (z = 0 disk), visible only from the head's side.
  const double wa = w.dot(a);
  if (std::abs(wa) > 1e-12) {
    const double t = -q0.dot(a) / wa;
    if (t > 1e-9 && t < t_max && (!best || t < best->t)) {
      const Eigen::Vector3d x = q0 + t * w;
      if (x.squaredNorm() <= r * r) {
        ToolHit h;
        h.t = t;
        h.part = ToolPart::kShaftCap;
        h.normal_in_cam = -a;
        h.z_tool_mm = 0.0;
        best = h;
      }
    }
  }
  // Head: sphere tracing inside its bounding sphere.
  const Eigen::Vector3d oc = o - f.head_center;
  const double b = oc.dot(w), c = oc.squaredNorm() - f.head_radius * f.head_radius;
  const double disc = b * b - c;
  if (disc > 0) {
    const double sq = std::sqrt(disc);
    double t = std::max(-b - sq, 1e-6);
    const double t_end = std::min({-b + sq, t_max, best ? best->t : 1e9});
    for (int i = 0; i < 96 && t < t_end; ++i) {
      const Eigen::Vector3d p_tool = f.tool_from_cam * (o + t * w - f.tip);
      ToolPart part;
      const double d = HeadDistance(p_tool, f.jaw_cos, f.jaw_sin, &part);
      const double eps = 2e-4 * t;  // well under a pixel's footprint
      if (d < eps) {
        // Normal from the field's gradient (tetrahedron of samples).
        const double h = 1e-3;
        const Eigen::Vector3d k0(1, -1, -1), k1(-1, -1, 1), k2(-1, 1, -1), k3(1, 1, 1);
        const Eigen::Vector3d g = k0 * HeadDistance(p_tool + h * k0, f.jaw_cos, f.jaw_sin) +
                                  k1 * HeadDistance(p_tool + h * k1, f.jaw_cos, f.jaw_sin) +
                                  k2 * HeadDistance(p_tool + h * k2, f.jaw_cos, f.jaw_sin) +
                                  k3 * HeadDistance(p_tool + h * k3, f.jaw_cos, f.jaw_sin);
        ToolHit hit;
        hit.t = t;
        hit.part = part;
        hit.normal_in_cam = (f.tool_from_cam.transpose() * g).normalized();
        hit.z_tool_mm = p_tool.z();
        return hit;
      }
      // The jaw field is not a true distance: step at 70 % of it.
      t += std::max(0.7 * d, 0.5 * eps);
    }
  }
  return best;
}

double ToolGeometry::ShadowCoverage(const Frame& f, const Eigen::Vector3d& point, const Eigen::Vector3d& light,
                                    double light_radius_mm, double extra_margin_mm) const {
  const Eigen::Vector3d p0 = f.tip - head_length_mm() * f.axis;
  const Eigen::Vector3d p1 = f.tip + o_.shaft_length_mm * f.axis;
  double s, t;
  ClosestSegmentParams(p0, p1, point, light, &s, &t);
  const Eigen::Vector3d on_axis = p0 + s * (p1 - p0);
  const Eigen::Vector3d on_ray = point + t * (light - point);
  const double dist = (on_axis - on_ray).norm();
  const double z = s * (o_.shaft_length_mm + head_length_mm()) - head_length_mm();
  const double radius = (z >= 0 ? o_.shaft_radius_mm : o_.shaft_radius_mm * 0.7) + extra_margin_mm;
  // Penumbra half-width at the occluder: light radius scaled by similar triangles.
  const double d_light = (light - on_ray).norm(), d_point = (on_ray - point).norm();
  if (t <= 0.0 || t >= 1.0) return 0.0;
  const double w = std::max(1e-3, light_radius_mm * d_point / (d_light + d_point));
  const double x = std::clamp((radius + w - dist) / (2 * w), 0.0, 1.0);
  return x * x * (3 - 2 * x);
}

std::optional<std::array<ShaftEdge3d, 2>> ShaftTangentEdges(const ToolPose& pose, double r) {
  const Eigen::Vector3d a = pose.axis_in_cam.normalized();
  const Eigen::Vector3d& T = pose.tip_in_cam_mm;
  const Eigen::Vector3d Tp = T - T.dot(a) * a;
  const double d = Tp.norm();
  if (d <= r * (1 + 1e-9)) return std::nullopt;
  const Eigen::Vector3d e1 = Tp / d, e2 = a.cross(e1);
  const double al = r / d, be = std::sqrt(1 - al * al);
  std::array<ShaftEdge3d, 2> out;
  for (int i = 0; i < 2; ++i) {
    const Eigen::Vector3d n = al * e1 + (i == 0 ? be : -be) * e2;
    out[i].plane_normal = n;
    out[i].point_at_tip_mm = T - r * n;  // n·(T - r n) = 0: on the plane, on the cylinder
  }
  return out;
}

Eigen::Vector3d NearRimPoint(const ToolPose& pose, double r) {
  const Eigen::Vector3d a = pose.axis_in_cam.normalized();
  const Eigen::Vector3d& T = pose.tip_in_cam_mm;
  const Eigen::Vector3d Tp = T - T.dot(a) * a;
  return T - r * Tp.normalized();
}

double DistanceToAxis(const ToolPose& pose, const Eigen::Vector3d& p) {
  const Eigen::Vector3d a = pose.axis_in_cam.normalized();
  const Eigen::Vector3d v = p - pose.tip_in_cam_mm;
  return (v - v.dot(a) * a).norm();
}

}  // namespace lapose
