// The executed grasp point (task_input.hpp): where the gripper's centre line enters the object's
// mesh, so a pinch across a body scores against the surface the user clicked, not the body axis.
#include "spacevla/sim_backend/task_input.hpp"

#include <gtest/gtest.h>

#include "spacevla/sim_backend/simulator.hpp"

namespace spacevla::sim_backend {
namespace {

struct Loaded {
  MjModelPtr m;
  MjDataPtr d;
  TabletopIndices idx;
};

Loaded load(const std::string& object, double yaw) {
  TabletopSpec spec;
  spec.assets_dir = SPACEVLA_ASSETS_DIR;
  spec.object = object;
  spec.x = 0.30;
  spec.y = 0.05;
  spec.yaw = yaw;
  Loaded l;
  l.m = load_tabletop(spec);
  l.d.reset(mj_makeData(l.m.get()));
  l.idx = TabletopIndices::find(l.m.get());
  reset_to_home(l.m.get(), l.d.get(), tabletop_start_q(SPACEVLA_ASSETS_DIR));
  return l;
}

TEST(ExecutedGraspPoint, PinchAcrossTheThermosBodyScoresOnTheSurfaceFacingTheGripper) {
  const double yaw = 0.7;
  Loaded l = load("thermos", yaw);
  const Eigen::Isometry3d T_world_object = object_pose(TabletopSpec{"thermos", 0.30, 0.05, yaw});
  // The body anchor (objects.json): (0.035, 0, 0.10), approach +x. Pads closing across the body
  // meet on its axis; the tool points along -approach.
  const Eigen::Vector3d anchor = T_world_object * Eigen::Vector3d(0.035, 0, 0.10);
  const Eigen::Vector3d axis_point = T_world_object * Eigen::Vector3d(0, 0, 0.10);
  const Eigen::Vector3d z_tool = -(T_world_object.linear() * Eigen::Vector3d::UnitX());
  const Eigen::Vector3d p = executed_grasp_point(l.m.get(), l.d.get(), l.idx, axis_point, z_tool);
  EXPECT_LT((p - anchor).norm(), 0.003) << "grasp point " << p.transpose() << ", anchor " << anchor.transpose();
  EXPECT_GT((axis_point - anchor).norm(), 0.03);  // what the pads' midpoint alone would have scored
}

TEST(ExecutedGraspPoint, TopDownRimGraspLandsOnTheRimAndAMissKeepsTheMidpoint) {
  Loaded l = load("mug", 0.0);
  const Eigen::Isometry3d T_world_object = object_pose(TabletopSpec{"mug", 0.30, 0.05, 0.0});
  // Rim anchor (-0.038, 0, 0.095): the pads' midpoint 1.5 cm down inside the wall, tool pointing down.
  const Eigen::Vector3d inside_wall = T_world_object * Eigen::Vector3d(-0.038, 0, 0.08);
  const Eigen::Vector3d p = executed_grasp_point(l.m.get(), l.d.get(), l.idx, inside_wall, -Eigen::Vector3d::UnitZ());
  EXPECT_NEAR(p.z(), 0.095, 0.004);
  EXPECT_NEAR((p - inside_wall).head<2>().norm(), 0.0, 1e-9);
  // A line that misses the mug entirely (next to it) leaves the midpoint as it was.
  const Eigen::Vector3d beside = T_world_object * Eigen::Vector3d(0.0, 0.2, 0.05);
  EXPECT_EQ(executed_grasp_point(l.m.get(), l.d.get(), l.idx, beside, -Eigen::Vector3d::UnitZ()), beside);
}

TEST(TaskStepInput, RestingObjectTouchesTheTableAndNoPads) {
  Loaded l = load("pot", 0.3);
  for (int i = 0; i < 200; ++i) mj_step(l.m.get(), l.d.get());  // settle
  const TaskStepInput in = task_step_input(l.m.get(), l.d.get(), l.idx);
  EXPECT_TRUE(in.object_on_table);
  EXPECT_FALSE(in.left_pad_contact);
  EXPECT_FALSE(in.right_pad_contact);
  EXPECT_LT(in.v_world_object.norm(), 0.02);
  EXPECT_NEAR(in.T_world_object.translation().x(), 0.30, 0.005);
  EXPECT_GT(in.p_object_centre.z(), 0.02);  // the centre site is above the footprint
  EXPECT_DOUBLE_EQ(in.time_s, l.d->time);
}

}  // namespace
}  // namespace spacevla::sim_backend
