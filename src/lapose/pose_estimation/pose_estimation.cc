#include "lapose/pose_estimation/pose_estimation.h"

#include <cmath>

#include "lapose/util/error.h"

namespace lapose {
namespace {

constexpr double kDeg = M_PI / 180.0;

Eigen::Vector3d Ray(const CameraModel& cam, const cv::Point2d& px) { return cam.BackProject(px); }

// Parameter s of the point on line (p + s·a) closest to the ray (t·w, t > 0).
double ClosestOnLineToRay(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& w) {
  // Minimise |p + s a − t w|²: [a·a  −a·w; −a·w  w·w] [s t] = [−a·p; w·p].
  const double aa = a.dot(a), aw = a.dot(w), ww = w.dot(w);
  const double det = aa * ww - aw * aw;
  return (aw * w.dot(p) - ww * a.dot(p)) / det;
}

}  // namespace

void PoseEstimationOptions::Check() const {
  if (!(shaft_radius_mm > 0) || !std::isfinite(shaft_radius_mm))
    throw InputError("pose.shaft_radius_mm must be positive (2.5 for a 5 mm instrument)");
  if (!(min_plane_angle_deg > 0 && min_plane_angle_deg < 90))
    throw InputError("pose.min_plane_angle_deg must be in (0, 90)");
  if (!(max_axis_to_ray_angle_deg > 90 && max_axis_to_ray_angle_deg <= 180))
    throw InputError("pose.max_axis_to_ray_angle_deg must be in (90, 180]");
}

PoseEstimator::PoseEstimator(const PoseEstimationOptions& options) : o_(options) { o_.Check(); }

PoseEstimate PoseEstimator::Process(const PoseEstimationInput& in, const CameraModel& cam) const {
  PoseEstimate out;
  const double r = o_.shaft_radius_mm;
  auto fail = [&](const std::string& why) {
    out.ok = false;
    out.reason = why;
    out.tip_in_cam_mm.setZero();
    out.axis_in_cam.setZero();
    return out;
  };
  for (const cv::Point2d* p : {&in.left.tip_px, &in.left.base_px, &in.right.tip_px, &in.right.base_px, &in.junction_px})
    if (!std::isfinite(p->x) || !std::isfinite(p->y)) return fail("non-finite input pixel");
  // Rays are undistorted before planes are formed: a straight 3D edge is
  // curved in a distorted image, its two points are not.
  const Eigen::Vector3d lt = Ray(cam, in.left.tip_px), lb = Ray(cam, in.left.base_px);
  const Eigen::Vector3d rt = Ray(cam, in.right.tip_px), rb = Ray(cam, in.right.base_px);
  const Eigen::Vector3d wm = Ray(cam, in.junction_px);
  Eigen::Vector3d nl = lt.cross(lb), nr = rt.cross(rb);
  if (nl.norm() < 1e-12 || nr.norm() < 1e-12) return fail("degenerate edge segment (its two points coincide)");
  nl.normalize();
  nr.normalize();
  // Orient both normals toward the shaft: the midline between the edges lies
  // on the + side of each tangent plane.
  const Eigen::Vector3d mid = (lt + lb + rt + rb).normalized();
  if (nl.dot(mid) < 0) nl = -nl;
  if (nr.dot(mid) < 0) nr = -nr;
  const double c = std::clamp(nl.dot(nr), -1.0, 1.0);
  if (std::acos(c) < o_.min_plane_angle_deg * kDeg) return fail("edge planes nearly parallel (shaft too thin or too far)");
  Eigen::Vector3d a = nl.cross(nr);
  if (a.norm() < 1e-12) return fail("edge planes coincide");
  a.normalize();
  // Toward the handle: from the tip ends of the edges toward their base ends.
  if (a.dot((lb + rb).normalized() - (lt + rt).normalized()) < 0) a = -a;
  const double d = r * std::sqrt(2.0 / (1.0 + c));
  if (!(d > r) || !std::isfinite(d)) return fail("camera inside the shaft cylinder");
  const Eigen::Vector3d xp = d * (nl + nr).normalized();  // = T⊥, the axis point nearest the camera
  // The junction ray must meet the axis in front of the camera and not along it.
  const double ray_axis_deg = std::acos(std::clamp(wm.dot(a), -1.0, 1.0)) / kDeg;
  if (ray_axis_deg > o_.max_axis_to_ray_angle_deg || ray_axis_deg < 180.0 - o_.max_axis_to_ray_angle_deg)
    return fail("tool points (nearly) along the line of sight");
  const double s = ClosestOnLineToRay(xp, a, wm);
  const Eigen::Vector3d q = xp + s * a;
  if (q.dot(wm) <= 0) return fail("junction behind the camera");
  out.tip_in_cam_mm = q - a * (q.dot(a) * r / d);
  out.axis_in_cam = a;
  out.axis_distance_mm = d;
  if (!out.tip_in_cam_mm.allFinite() || out.tip_in_cam_mm.z() <= 0) return fail("no finite tip in front of the camera");
  out.ok = true;
  return out;
}

Eigen::Vector3d PaperTipFormula(const Eigen::Vector3d& nl, const Eigen::Vector3d& nr, const Eigen::Vector3d& n1,
                                const Eigen::Vector3d& n2, double r) {
  const double c = std::clamp(nl.dot(nr), -1.0, 1.0);
  const Eigen::Vector3d xp = (nl + nr).normalized() * (r / std::cos(0.5 * std::acos(c)));
  // The first two terms of the printed formula intersect the junction ray with
  // the axis line through X_P (the point Q of the exact derivation) ...
  const Eigen::Vector3d q = xp + ClosestOnLineToRay(xp, n1, n2) * n1;
  // ... and the last moves r/tan θ12 along the viewing ray n2.
  const double theta12 = std::acos(std::clamp(n1.dot(n2), -1.0, 1.0));
  return q - n2 * (r / std::tan(theta12));
}

}  // namespace lapose
