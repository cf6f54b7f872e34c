#include "lapose/synth/motion.h"

#include <gtest/gtest.h>

#include "lapose/util/error.h"

namespace lapose {
namespace {

TEST(Motion, EveryPathStaysInTheCubeAndPassesThroughTheIncision) {
  WorkspaceOptions ws;
  MotionOptions mo;
  const Eigen::Vector3d inc(ws.incision_mm[0], ws.incision_mm[1], ws.incision_mm[2]);
  const Eigen::Vector3d c(ws.cube_center_mm[0], ws.cube_center_mm[1], ws.cube_center_mm[2]);
  for (const auto& name : AllPathNames()) {
    for (uint64_t seed = 0; seed < 5; ++seed) {
      const ToolMotion m = ToolMotion::Create(*ParsePathName(name), ws, mo, 50, 20, seed);
      double travelled = 0;
      Eigen::Vector3d prev = m.At(0).tip_mm;
      for (double t = 0; t <= 20; t += 1 / 30.0) {
        const ToolStateWorld s = m.At(t);
        EXPECT_LE((s.tip_mm - c).cwiseAbs().maxCoeff(), 0.5 * ws.cube_size_mm + 1e-9) << name;
        const Eigen::Vector3d v = inc - s.tip_mm;
        EXPECT_LE((v - v.dot(s.axis) * s.axis).norm(), 1e-6) << name;  // incision on the axis
        EXPECT_GT(v.dot(s.axis), 0) << name;                            // axis points to the handle
        EXPECT_NEAR(s.x_axis.dot(s.axis), 0, 1e-9);
        EXPECT_GE(s.jaw_opening_deg, 0);
        EXPECT_LE(s.jaw_opening_deg, 50 + 1e-9);
        travelled += (s.tip_mm - prev).norm();
        prev = s.tip_mm;
      }
      EXPECT_GT(travelled / 20.0, 5.0) << name << ": the tip should move";
      EXPECT_LT(travelled / 20.0, 80.0) << name;
    }
  }
}

TEST(Motion, SameSeedSamePath) {
  const ToolMotion a = ToolMotion::Create(PathKind::kSpiral, {}, {}, 50, 5, 42);
  const ToolMotion b = ToolMotion::Create(PathKind::kSpiral, {}, {}, 50, 5, 42);
  const ToolMotion c = ToolMotion::Create(PathKind::kSpiral, {}, {}, 50, 5, 43);
  EXPECT_EQ(a.At(1.234).tip_mm, b.At(1.234).tip_mm);
  EXPECT_NE(a.At(1.234).tip_mm, c.At(1.234).tip_mm);
}

TEST(Motion, ImpossibleWorkspacesAreRefused) {
  WorkspaceOptions ws;
  ws.cube_center_mm = {0, 0, 10};  // cube pokes through the floor
  EXPECT_THROW(ws.Check(), InputError);
  ws = {};
  ws.incision_mm[2] = 100;  // not on the lid
  EXPECT_THROW(ws.Check(), InputError);
  ws = {};
  ws.cube_size_mm = 400;
  EXPECT_THROW(ws.Check(), InputError);
}

}  // namespace
}  // namespace lapose
