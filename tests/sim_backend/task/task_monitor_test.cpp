#include "spacevla/sim_backend/task_monitor.hpp"

#include <gtest/gtest.h>

namespace spacevla::sim_backend {
namespace {

using Eigen::Vector3d;

// A scripted episode at 10 Hz: the object (rest height 0) at the origin, grasp anchor on its +x side
// at 5 cm height, place anchor at (0.3, 0, 0).
class Episode {
 public:
  explicit Episode(const TaskRules& rules = {}) {
    anchors_.p_object_grasp = Vector3d(0.04, 0, 0.05);
    anchors_.grasp_radius_m = 0.02;
    anchors_.p_world_place = Vector3d(0.3, 0, 0);
    anchors_.place_radius_m = 0.03;
    monitor_.reset(anchors_, 0.0, rules);
  }
  // Advances `seconds` with the object at `position`, pads touching or not.
  const TaskEvents& hold(double seconds, const Vector3d& position, bool pads, bool on_table,
                         const Vector3d& grasp_point_world = Vector3d::Zero(), const Vector3d& velocity = Vector3d::Zero()) {
    const int steps = static_cast<int>(seconds / 0.1 + 0.5);
    for (int i = 0; i < steps; ++i) {
      t_ += 0.1;
      TaskStepInput in;
      in.time_s = t_;
      in.T_world_object = Eigen::Isometry3d(Eigen::Translation3d(position));
      in.p_object_centre = Vector3d(0, 0, 0.05);
      in.v_world_object = velocity;
      in.left_pad_contact = in.right_pad_contact = pads;
      in.p_world_grasp_point = grasp_point_world;
      in.object_on_table = on_table;
      last_ = monitor_.update(in);
      if (last_.grasp_done_now) ++grasp_done_edges_;
    }
    return last_;
  }
  int grasp_done_edges() const { return grasp_done_edges_; }

 private:
  TaskAnchors anchors_;
  TaskMonitor monitor_;
  TaskEvents last_;
  double t_ = 0;
  int grasp_done_edges_ = 0;
};

TEST(TaskMonitor, PickAtTheGreenRegionAndPlaceOnTheBlueOneSucceeds) {
  Episode ep;
  EXPECT_FALSE(ep.hold(1.0, Vector3d::Zero(), false, true).grasped);
  // Pads close 5 mm from the grasp anchor: the grasp point is recorded.
  auto e = ep.hold(0.2, Vector3d::Zero(), true, true, Vector3d(0.045, 0, 0.05));
  EXPECT_NEAR(e.grasp_distance_m, 0.005, 1e-12);
  EXPECT_FALSE(e.grasped);  // not lifted yet
  e = ep.hold(0.3, Vector3d(0, 0, 0.06), true, false, Vector3d(0.045, 0, 0.11));
  EXPECT_TRUE(e.grasped);
  EXPECT_FALSE(e.grasp_done);  // not yet held for 0.5 s
  e = ep.hold(0.3, Vector3d(0.1, 0, 0.08), true, false, Vector3d(0.145, 0, 0.13));
  EXPECT_TRUE(e.grasp_done);
  EXPECT_TRUE(e.grasp_success);
  EXPECT_EQ(ep.grasp_done_edges(), 1);
  // Carried over the blue region, set down, released, at rest for 1 s.
  ep.hold(0.5, Vector3d(0.31, 0.01, 0.0), true, true, Vector3d(0.35, 0.01, 0.05));
  e = ep.hold(0.1, Vector3d(0.31, 0.01, 0.0), false, true);
  EXPECT_TRUE(e.released);
  EXPECT_FALSE(e.placed);
  e = ep.hold(1.2, Vector3d(0.31, 0.01, 0.0), false, true);
  EXPECT_TRUE(e.placed);
  EXPECT_TRUE(e.place_success);
  EXPECT_TRUE(e.done);
  EXPECT_NEAR(e.place_distance_m, std::sqrt(0.01 * 0.01 + 0.01 * 0.01), 1e-12);
  EXPECT_EQ(ep.grasp_done_edges(), 1);
}

TEST(TaskMonitor, AGraspOutsideTheGreenRegionIsNotAGraspSuccess) {
  Episode ep;
  ep.hold(0.2, Vector3d::Zero(), true, true, Vector3d(-0.04, 0, 0.05));  // opposite side: 8 cm away
  const auto e = ep.hold(1.0, Vector3d(0, 0, 0.07), true, false, Vector3d(-0.04, 0, 0.12));
  EXPECT_TRUE(e.grasp_done);  // the grasp anchor is still retired
  EXPECT_FALSE(e.grasp_success);
  EXPECT_NEAR(e.grasp_distance_m, 0.08, 1e-12);
  // ...and a perfect placement afterwards does not make the task a success.
  ep.hold(0.1, Vector3d(0.3, 0, 0), false, true);
  const auto placed = ep.hold(1.5, Vector3d(0.3, 0, 0), false, true);
  EXPECT_TRUE(placed.placed);
  EXPECT_FALSE(placed.place_success);
}

TEST(TaskMonitor, ABriefLiftIsNotAStableGrasp) {
  Episode ep;
  ep.hold(0.2, Vector3d::Zero(), true, true, Vector3d(0.04, 0, 0.05));
  ep.hold(0.3, Vector3d(0, 0, 0.06), true, false, Vector3d(0.04, 0, 0.11));
  const auto e = ep.hold(0.3, Vector3d(0, 0, 0.0), false, true);  // slipped out after 0.3 s
  EXPECT_FALSE(e.grasp_done);
  EXPECT_FALSE(e.released);
  EXPECT_EQ(ep.grasp_done_edges(), 0);
}

TEST(TaskMonitor, PlacementNeedsTheObjectAtRest) {
  Episode ep;
  ep.hold(0.2, Vector3d::Zero(), true, true, Vector3d(0.04, 0, 0.05));
  ep.hold(0.7, Vector3d(0, 0, 0.07), true, false, Vector3d(0.04, 0, 0.12));
  ep.hold(0.1, Vector3d(0.3, 0, 0), false, true);
  // Sliding at 5 cm/s: never at rest, never placed.
  EXPECT_FALSE(ep.hold(2.0, Vector3d(0.3, 0, 0), false, true, Vector3d::Zero(), Vector3d(0.05, 0, 0)).placed);
  EXPECT_TRUE(ep.hold(1.1, Vector3d(0.3, 0, 0), false, true).placed);
}

TEST(TaskMonitor, ADropOffTheTableEndsTheEpisode) {
  Episode ep;
  ep.hold(0.2, Vector3d::Zero(), true, true, Vector3d(0.04, 0, 0.05));
  ep.hold(0.7, Vector3d(0, 0, 0.07), true, false, Vector3d(0.04, 0, 0.12));
  const auto e = ep.hold(0.2, Vector3d(0.9, 0, -0.5), false, false);
  EXPECT_TRUE(e.dropped);
  EXPECT_TRUE(e.done);
  EXPECT_FALSE(e.place_success);
}

// The table's collision surface is an unbounded plane: an object carried past the top's edge and
// let go rests "on" it at table height, but it has left the table.
TEST(TaskMonitor, LeavingTheTableFootprintIsADrop) {
  TaskRules rules;
  rules.table_x_min_m = -0.2;
  rules.table_x_max_m = 1.0;
  rules.table_y_min_m = -0.4;
  rules.table_y_max_m = 0.4;
  Episode ep(rules);
  EXPECT_FALSE(ep.hold(0.5, Vector3d(0.9, 0.35, 0), false, true).dropped);  // near the edge: still on
  const auto e = ep.hold(0.2, Vector3d(0.9, 0.45, 0), false, true);
  EXPECT_TRUE(e.dropped);
  EXPECT_TRUE(e.done);
}

// 300 steps of 0.1 s sum to 29.999999999999 in floating point: that is the 30 s limit.
TEST(TaskMonitor, TheTimeLimitCountsSummedTimesteps) {
  Episode ep;
  EXPECT_FALSE(ep.hold(29.9, Vector3d::Zero(), false, true).done);
  const auto e = ep.hold(0.1, Vector3d::Zero(), false, true);
  EXPECT_TRUE(e.timed_out);
  EXPECT_TRUE(e.done);
}

TEST(TaskMonitor, TheTimeLimitEndsTheEpisode) {
  Episode ep;
  const auto before = ep.hold(29.5, Vector3d::Zero(), false, true);
  EXPECT_FALSE(before.done);
  const auto after = ep.hold(0.6, Vector3d::Zero(), false, true);
  EXPECT_TRUE(after.timed_out);
  EXPECT_TRUE(after.done);
  EXPECT_EQ(after.grasp_distance_m, -1);  // never touched
}

}  // namespace
}  // namespace spacevla::sim_backend
