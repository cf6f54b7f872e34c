#include "lapose/synth/motion.h"

#include <algorithm>
#include <cmath>

#include "lapose/util/error.h"
#include "lapose/util/random.h"

namespace lapose {
namespace {

Eigen::Vector3d ToEigen(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }

Eigen::Vector3d RandomUnit(Rng& rng) {
  Eigen::Vector3d v(rng.Normal(), rng.Normal(), rng.Normal());
  return v.norm() > 1e-9 ? v.normalized() : Eigen::Vector3d::UnitX();
}

// Two unit vectors orthogonal to n and to each other.
void Basis(const Eigen::Vector3d& n, Eigen::Vector3d* u, Eigen::Vector3d* v) {
  const Eigen::Vector3d h = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  *u = n.cross(h).normalized();
  *v = n.cross(*u);
}

// A random centre such that a ball of `radius` around it stays in the cube of half size h.
Eigen::Vector3d CentreFor(Rng& rng, double h, double radius) {
  const double room = std::max(0.0, h - radius);
  return {rng.Uniform(-room, room), rng.Uniform(-room, room), rng.Uniform(-room, room)};
}

}  // namespace

double MinimumJerk(double s) {
  s = std::clamp(s, 0.0, 1.0);
  return s * s * s * (10 - 15 * s + 6 * s * s);
}

void WorkspaceOptions::Check() const {
  const double h = 0.5 * cube_size_mm;
  if (!(cube_size_mm > 0)) throw InputError("workspace.cube_size_mm must be positive");
  if (!(floor_size_mm[0] > 0 && floor_size_mm[1] > 0 && lid_height_mm > 0))
    throw InputError("workspace: floor_size_mm and lid_height_mm must be positive");
  const Eigen::Vector3d c = ToEigen(cube_center_mm);
  if (c.z() - h < 0 || c.z() + h > lid_height_mm || std::abs(c.x()) + h > 0.5 * floor_size_mm[0] ||
      std::abs(c.y()) + h > 0.5 * floor_size_mm[1])
    throw InputError("workspace: the tip cube (centre " + std::to_string(c.x()) + ", " + std::to_string(c.y()) + ", " +
                     std::to_string(c.z()) + " mm, size " + std::to_string(cube_size_mm) +
                     " mm) does not fit inside the box (floor at z = 0, lid at z = " + std::to_string(lid_height_mm) +
                     " mm); move or shrink the cube");
  if (std::abs(incision_mm[2] - lid_height_mm) > 1e-9)
    throw InputError("workspace.incision_mm: the incision must lie on the lid (z = lid_height_mm = " +
                     std::to_string(lid_height_mm) + ")");
  if (std::abs(incision_mm[0]) > 0.5 * floor_size_mm[0] || std::abs(incision_mm[1]) > 0.5 * floor_size_mm[1])
    throw InputError("workspace.incision_mm lies outside the lid");
  if (incision_mm[2] < c.z() + h + 20.0)
    throw InputError("workspace: the incision must be at least 20 mm above the top of the tip cube");
}

void MotionOptions::Check() const {
  if (!(speed_mm_s > 0 && speed_mm_s <= 500)) throw InputError("motion.speed_mm_s must be in (0, 500]");
  if (!(roll_amplitude_deg >= 0 && roll_amplitude_deg <= 360)) throw InputError("motion.roll_amplitude_deg must be in [0, 360]");
}

const char* PathName(PathKind kind) {
  switch (kind) {
    case PathKind::kCircle: return "circle";
    case PathKind::kSinusoid: return "sinusoid";
    case PathKind::kSpiral: return "spiral";
    case PathKind::kWaypoints: return "waypoints";
    case PathKind::kReachGrasp: return "reach_grasp";
  }
  return "?";
}

std::optional<PathKind> ParsePathName(const std::string& name) {
  for (PathKind k : {PathKind::kCircle, PathKind::kSinusoid, PathKind::kSpiral, PathKind::kWaypoints, PathKind::kReachGrasp})
    if (name == PathName(k)) return k;
  return std::nullopt;
}

std::vector<std::string> AllPathNames() { return {"circle", "sinusoid", "spiral", "waypoints", "reach_grasp"}; }

ToolMotion ToolMotion::Create(PathKind kind, const WorkspaceOptions& ws, const MotionOptions& mo,
                              double max_jaw_deg, double duration_s, uint64_t seed) {
  ws.Check();
  mo.Check();
  Rng rng(seed);
  ToolMotion m;
  m.kind_ = kind;
  m.incision_ = ToEigen(ws.incision_mm);
  m.center_ = ToEigen(ws.cube_center_mm);
  const double h = 0.5 * ws.cube_size_mm - 2.0;  // keep 2 mm inside the cube
  const double speed = mo.speed_mm_s * rng.Uniform(0.7, 1.3);
  switch (kind) {
    case PathKind::kCircle: {
      m.a0_ = rng.Uniform(0.35, 0.85) * h;  // radius
      m.center_ += CentreFor(rng, h, m.a0_);
      Basis(RandomUnit(rng), &m.u_, &m.v_);
      m.omega0_ = speed / m.a0_;
      m.phase_ = rng.Uniform(0, 2 * M_PI);
      break;
    }
    case PathKind::kSinusoid: {
      m.a0_ = rng.Uniform(0.45, 0.7) * h;   // sweep amplitude
      m.a1_ = rng.Uniform(0.15, 0.3) * h;   // oscillation amplitude
      m.center_ += CentreFor(rng, h, std::hypot(m.a0_, m.a1_));
      Basis(RandomUnit(rng), &m.u_, &m.v_);
      m.cycles_ = 2 + rng.Int(3);
      // Mean speed of the sinusoidal trace ≈ sweep speed × arc-length factor.
      const double arc = std::sqrt(1 + std::pow(M_PI * m.cycles_ * m.a1_ / m.a0_, 2) * 0.5);
      m.omega0_ = speed / (m.a0_ * arc) * (M_PI / 2);
      m.phase_ = rng.Uniform(0, 2 * M_PI);
      break;
    }
    case PathKind::kSpiral: {
      m.a0_ = rng.Uniform(0.15, 0.25) * h;  // inner radius
      m.a1_ = rng.Uniform(0.55, 0.75) * h;  // outer radius
      m.a2_ = rng.Uniform(0.2, 0.35) * h;   // half height
      m.center_ += CentreFor(rng, h, std::hypot(m.a1_, m.a2_));
      m.w_ = RandomUnit(rng);
      Basis(m.w_, &m.u_, &m.v_);
      m.omega0_ = speed / (0.5 * (m.a0_ + m.a1_));
      m.omega1_ = m.omega0_ / rng.Uniform(5, 8);   // radius breathing
      m.omega2_ = m.omega0_ / rng.Uniform(7, 11);  // height drift
      m.phase_ = rng.Uniform(0, 2 * M_PI);
      break;
    }
    case PathKind::kWaypoints:
    case PathKind::kReachGrasp: {
      const bool grasp = kind == PathKind::kReachGrasp;
      auto random_point = [&](bool low) {
        Eigen::Vector3d p(rng.Uniform(-h, h), rng.Uniform(-h, h), low ? rng.Uniform(-h, -0.7 * h) : rng.Uniform(-h, h));
        return Eigen::Vector3d(m.center_ + p);
      };
      double t = 0;
      Eigen::Vector3d p = grasp ? Eigen::Vector3d(m.center_ + Eigen::Vector3d(0, 0, 0.4 * h)) : random_point(false);
      m.keys_.push_back({0, p});
      bool holding = false;
      double jaw = grasp ? rng.Uniform(25, max_jaw_deg) : 0.0;
      m.jaw_keys_.push_back({0, jaw});
      auto move_to = [&](const Eigen::Vector3d& q, double speed_scale) {
        const double dist = (q - p).norm();
        t += std::max(0.35, dist / (speed * speed_scale));
        p = q;
        m.keys_.push_back({t, p});
      };
      auto dwell = [&](double s) {
        t += s;
        m.keys_.push_back({t, p});
      };
      while (t < duration_s + 1.0) {
        if (!grasp) {
          move_to(random_point(false), 1.0);
          if (rng.Chance(0.3)) dwell(rng.Uniform(0.15, 0.6));
          continue;
        }
        // Reach above a target, descend, close (or open) the jaws, lift.
        const Eigen::Vector3d target = random_point(true);
        const Eigen::Vector3d above = target + Eigen::Vector3d(0, 0, rng.Uniform(0.5, 0.9) * h);
        move_to(above, 1.0);
        move_to(target, 0.5);
        dwell(0.1);
        m.jaw_keys_.push_back({t, jaw});
        jaw = holding ? rng.Uniform(25, max_jaw_deg) : 0.0;
        holding = !holding;
        dwell(0.45);
        m.jaw_keys_.push_back({t, jaw});
        move_to(above, 0.6);
      }
      break;
    }
  }
  if (kind != PathKind::kReachGrasp && mo.animate_jaws && max_jaw_deg > 0) {
    double t = 0, jaw = rng.Chance(0.5) ? 0.0 : rng.Uniform(15, max_jaw_deg);
    m.jaw_keys_ = {{0, jaw}};
    while (t < duration_s + 1.0) {
      t += rng.Uniform(0.8, 3.0);
      m.jaw_keys_.push_back({t, jaw});
      jaw = jaw > 0 ? 0.0 : rng.Uniform(15, max_jaw_deg);
      t += rng.Uniform(0.25, 0.5);
      m.jaw_keys_.push_back({t, jaw});
    }
  } else if (m.jaw_keys_.empty()) {
    m.jaw_keys_ = {{0, 0.0}};
  }
  m.roll_amp_rad_ = mo.roll_amplitude_deg * M_PI / 180.0 * rng.Uniform(0.3, 1.0);
  m.roll_omega_ = 2 * M_PI / rng.Uniform(4, 10);
  m.roll_phase_ = rng.Uniform(0, 2 * M_PI);
  return m;
}

Eigen::Vector3d ToolMotion::TipAt(double t) const {
  switch (kind_) {
    case PathKind::kCircle: {
      const double a = omega0_ * t + phase_;
      return center_ + a0_ * (std::cos(a) * u_ + std::sin(a) * v_);
    }
    case PathKind::kSinusoid: {
      const double x = std::sin(omega0_ * t + phase_);  // -1..1 along the sweep
      return center_ + a0_ * x * u_ + a1_ * std::sin(M_PI * cycles_ * x) * v_;
    }
    case PathKind::kSpiral: {
      const double a = omega0_ * t + phase_;
      const double r = a0_ + (a1_ - a0_) * 0.5 * (1 - std::cos(omega1_ * t));
      return center_ + r * (std::cos(a) * u_ + std::sin(a) * v_) + a2_ * std::sin(omega2_ * t) * w_;
    }
    default: {
      if (t <= keys_.front().t_s) return keys_.front().p;
      for (size_t i = 1; i < keys_.size(); ++i) {
        if (t <= keys_[i].t_s) {
          const double s = (t - keys_[i - 1].t_s) / (keys_[i].t_s - keys_[i - 1].t_s);
          return keys_[i - 1].p + MinimumJerk(s) * (keys_[i].p - keys_[i - 1].p);
        }
      }
      return keys_.back().p;
    }
  }
}

double ToolMotion::JawAt(double t) const {
  if (t <= jaw_keys_.front().t_s) return jaw_keys_.front().deg;
  for (size_t i = 1; i < jaw_keys_.size(); ++i) {
    if (t <= jaw_keys_[i].t_s) {
      const double span = jaw_keys_[i].t_s - jaw_keys_[i - 1].t_s;
      const double s = span > 0 ? (t - jaw_keys_[i - 1].t_s) / span : 1.0;
      return jaw_keys_[i - 1].deg + MinimumJerk(s) * (jaw_keys_[i].deg - jaw_keys_[i - 1].deg);
    }
  }
  return jaw_keys_.back().deg;
}

ToolStateWorld ToolMotion::At(double t) const {
  ToolStateWorld s;
  s.tip_mm = TipAt(t);
  s.axis = (incision_ - s.tip_mm).normalized();
  Eigen::Vector3d x0 = s.axis.cross(Eigen::Vector3d::UnitZ());
  x0 = x0.norm() > 1e-6 ? x0.normalized() : Eigen::Vector3d::UnitX();
  const double roll = roll_amp_rad_ * std::sin(roll_omega_ * t + roll_phase_);
  s.x_axis = std::cos(roll) * x0 + std::sin(roll) * s.axis.cross(x0);
  s.jaw_opening_deg = JawAt(t);
  return s;
}

}  // namespace lapose
