// The box trainer's geometry and the instrument's motion inside it.
//
// World frame: origin at the centre of the box floor, z up, millimetres. The
// tissue phantom lies on the floor (z = 0); the lid is at lid_height_mm; the
// instrument enters through the incision point on the lid (remote centre of
// motion) and its tip moves inside a cube. Every path is a continuous function
// of time, so motion blur can sample any instant within an exposure.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <optional>
#include <string>
#include <vector>

namespace lapose {

struct WorkspaceOptions {
  // Box floor size (mm, x by y), centred at the world origin.
  std::array<double, 2> floor_size_mm = {340.0, 280.0};
  // Height of the lid above the floor (mm).
  double lid_height_mm = 190.0;
  // Incision point (world mm); its z must equal lid_height_mm.
  std::array<double, 3> incision_mm = {-125.0, 20.0, 190.0};
  // Centre (world mm) and edge length (mm) of the cube the tip moves in.
  std::array<double, 3> cube_center_mm = {0.0, 0.0, 48.0};
  double cube_size_mm = 60.0;
  void Check() const;
};

enum class PathKind { kCircle, kSinusoid, kSpiral, kWaypoints, kReachGrasp };
const char* PathName(PathKind kind);
std::optional<PathKind> ParsePathName(const std::string& name);
std::vector<std::string> AllPathNames();

struct MotionOptions {
  // Mean tip speed (mm/s); trainees move at 10-50 mm/s.
  double speed_mm_s = 25.0;
  // Amplitude of the slow roll about the shaft (deg).
  double roll_amplitude_deg = 45.0;
  // Open and close the jaws during paths other than reach-and-grasp.
  bool animate_jaws = true;
  void Check() const;
};

struct ToolStateWorld {
  Eigen::Vector3d tip_mm;  // world frame
  Eigen::Vector3d axis;    // unit, tip -> handle (through the incision)
  Eigen::Vector3d x_axis;  // roll reference, ⟂ axis
  double jaw_opening_deg = 0.0;
};

class ToolMotion {
 public:
  // A path of `duration_s` seconds, deterministic in `seed`.
  static ToolMotion Create(PathKind kind, const WorkspaceOptions& ws, const MotionOptions& mo,
                           double max_jaw_opening_deg, double duration_s, uint64_t seed);
  ToolStateWorld At(double t_s) const;
  PathKind kind() const { return kind_; }

 private:
  struct Key {
    double t_s;
    Eigen::Vector3d p;
  };
  struct JawKey {
    double t_s;
    double deg;
  };
  Eigen::Vector3d TipAt(double t) const;
  double JawAt(double t) const;

  PathKind kind_ = PathKind::kCircle;
  Eigen::Vector3d incision_, center_;
  // Parameters of the analytic paths.
  Eigen::Vector3d u_, v_, w_;
  double a0_ = 0, a1_ = 0, a2_ = 0, omega0_ = 0, omega1_ = 0, omega2_ = 0, phase_ = 0, cycles_ = 0;
  std::vector<Key> keys_;  // waypoint paths (minimum-jerk between keys)
  std::vector<JawKey> jaw_keys_;
  double roll_amp_rad_ = 0, roll_omega_ = 0, roll_phase_ = 0;
};

// Minimum-jerk blend from 0 to 1 for s in [0, 1] (Flash & Hogan 1985).
double MinimumJerk(double s);

}  // namespace lapose
