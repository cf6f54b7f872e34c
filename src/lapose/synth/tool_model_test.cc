#include "lapose/synth/tool_model.h"

#include <gtest/gtest.h>

#include "lapose/util/random.h"

namespace lapose {
namespace {

ToolPose RandomPose(Rng& rng) {
  ToolPose p;
  p.tip_in_cam_mm = {rng.Uniform(-30, 30), rng.Uniform(-20, 20), rng.Uniform(65, 140)};
  // Handle up and back toward the camera, as through a lid incision.
  const Eigen::Vector3d incision(rng.Uniform(-150, 150), rng.Uniform(-150, -60), rng.Uniform(-30, 40));
  p.axis_in_cam = (incision - p.tip_in_cam_mm).normalized();
  p.x_in_cam = p.axis_in_cam.unitOrthogonal();
  p.jaw_opening_deg = rng.Uniform(0, 50);
  return p;
}

TEST(ToolModel, TangentPlanesTouchTheCylinderAndContainTheCamera) {
  Rng rng(11);
  for (int i = 0; i < 500; ++i) {
    const ToolPose p = RandomPose(rng);
    const auto edges = ShaftTangentEdges(p, 2.5);
    ASSERT_TRUE(edges);
    for (const auto& e : *edges) {
      EXPECT_NEAR(e.plane_normal.norm(), 1.0, 1e-12);
      EXPECT_NEAR(e.plane_normal.dot(p.tip_in_cam_mm), 2.5, 1e-9);  // axis at distance r, on the + side
      EXPECT_NEAR(e.plane_normal.dot(p.axis_in_cam), 0.0, 1e-12);    // the plane contains the axis direction
      EXPECT_NEAR(e.plane_normal.dot(e.point_at_tip_mm), 0.0, 1e-9);  // line lies in the plane through the origin
      EXPECT_NEAR(DistanceToAxis(p, e.point_at_tip_mm), 2.5, 1e-9);   // and on the shaft surface
    }
    // The two normals are distinct tangents, so their cross product is the axis.
    const Eigen::Vector3d c = (*edges)[1].plane_normal.cross((*edges)[0].plane_normal).normalized();
    EXPECT_NEAR(std::abs(c.dot(p.axis_in_cam)), 1.0, 1e-9);
  }
}

TEST(ToolModel, RayCastHitsTheShaftSurfaceExactly) {
  ToolGeometry tool{ToolGeometryOptions{}};
  Rng rng(5);
  for (int i = 0; i < 300; ++i) {
    const ToolPose p = RandomPose(rng);
    const auto f = tool.MakeFrame(p);
    // Aim at a random point on the visible side of the shaft, 10..60 mm from the tip.
    const Eigen::Vector3d on_axis = p.tip_in_cam_mm + rng.Uniform(10, 60) * p.axis_in_cam;
    const Eigen::Vector3d dir = on_axis.normalized();
    const auto hit = tool.Intersect(f, Eigen::Vector3d::Zero(), dir);
    ASSERT_TRUE(hit);
    EXPECT_EQ(hit->part, ToolPart::kShaft);
    EXPECT_NEAR(DistanceToAxis(p, hit->t * dir), 2.5, 1e-9);
    EXPECT_LT(hit->t, on_axis.norm());
    // A ray that passes 3 mm beside the shaft misses it (well away from the head).
    const Eigen::Vector3d side = p.axis_in_cam.cross(dir).normalized();
    const Eigen::Vector3d miss = (on_axis + 3.2 * side).normalized();
    const auto m = tool.Intersect(f, Eigen::Vector3d::Zero(), miss);
    if (m) {
      EXPECT_NE(m->part, ToolPart::kShaft);
    }
  }
}

TEST(ToolModel, HeadIsNarrowerThanTheShaftAndJawsOpen) {
  ToolGeometryOptions o;
  ToolGeometry tool(o);
  // Just distal of the junction, the ring is inside the shaft radius.
  EXPECT_LT(tool.HeadDistance({0, 0, -0.5}, 1, 0), 0);
  EXPECT_GT(tool.HeadDistance({0, o.shaft_radius_mm * 0.97, -0.5}, 1, 0), 0);
  // A point between the open jaws' tips is outside both jaws; closed, it is inside.
  const double z = -(o.ring_length_mm + o.clevis_length_mm + 0.6 * o.jaw_length_mm);
  const double half = 20 * M_PI / 180;
  EXPECT_LT(tool.HeadDistance({0, 0.3, z}, 1, 0), 0);
  EXPECT_GT(tool.HeadDistance({0, 0.3 * 0, z}, std::cos(half), std::sin(half)), 0);
}

}  // namespace
}  // namespace lapose
