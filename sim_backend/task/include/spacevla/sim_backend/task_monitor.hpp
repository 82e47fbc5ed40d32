// Task events and the paper's success rules (docs/DESIGN.md §7), as plain logic over one observation per
// control step. The simulator fills TaskStepInput from MuJoCo (pad contacts, object pose); this module
// never touches mjData, so the rules are tested on their own.
//
// Rules (defaults in TaskRules):
//   grasp point   where both pads first touch the object, the point where the gripper's centre line
//                 enters the object's surface (the caller computes it: task_input.hpp), kept in the
//                 OBJECT frame (the object moves afterwards). Not the pads' midpoint itself: a pinch
//                 across a thermos body puts that on the body axis, a radius away from any surface
//                 anchor a user could click, while the entry point is the surface patch between the
//                 fingers, the one the user marked.
//   grasped       both pads touch the object and it is lifted >= lift_height_m above its rest height.
//   grasp done    grasped continuously for grasp_stable_s. The grasp anchor is retired then (paper
//                 §3.1), whether or not the grasp was in the green region.
//   grasp success grasp done and the grasp point within the grasp anchor's radius (+ slack).
//   released      after grasp done, neither pad touches the object.
//   placed        after release, the object rests on the table (touching it, speed < rest_speed) for
//                 place_stable_s.
//   place success placed, grasp success, and the object centre's horizontal distance to the place
//                 anchor centre within the place anchor's radius.
//   done          placed, dropped (object centre below rest height - drop_depth_m, or outside the
//                 table top's footprint: off the table), or the time limit (time_s within 1 us of
//                 time_limit_s counts: MuJoCo's summed timesteps read 29.999999999994 after 300 steps).
// Distances: grasp point to grasp-anchor centre (object frame, m); object centre after release to
// place-anchor centre (horizontal, m).
#pragma once

#include <Eigen/Geometry>

#include <limits>

namespace spacevla::sim_backend {

struct TaskRules {
  double lift_height_m = 0.05;
  double grasp_stable_s = 0.5;
  double place_stable_s = 1.0;
  double rest_speed_mps = 0.02;
  double drop_depth_m = 0.10;
  double time_limit_s = 30.0;
  double grasp_region_slack_m = 0.0;
  // The table top's footprint (world x, y). An object whose centre leaves it has fallen off: the
  // table's collision surface is an unbounded plane (tabletop.cpp), so it would not drop below.
  // Unbounded by default; the Simulator sets the tabletop's.
  double table_x_min_m = -std::numeric_limits<double>::infinity();
  double table_x_max_m = std::numeric_limits<double>::infinity();
  double table_y_min_m = -std::numeric_limits<double>::infinity();
  double table_y_max_m = std::numeric_limits<double>::infinity();
};

struct TaskAnchors {
  Eigen::Vector3d p_object_grasp = Eigen::Vector3d::Zero();  // grasp anchor centre, object frame
  double grasp_radius_m = 0.02;
  Eigen::Vector3d p_world_place = Eigen::Vector3d::Zero();   // place anchor centre, world frame
  double place_radius_m = 0.03;
};

struct TaskStepInput {
  double time_s = 0;                                        // since reset
  Eigen::Isometry3d T_world_object = Eigen::Isometry3d::Identity();
  Eigen::Vector3d p_object_centre = Eigen::Vector3d::Zero(); // object centre in its own frame
  Eigen::Vector3d v_world_object = Eigen::Vector3d::Zero();  // linear velocity, m/s
  bool left_pad_contact = false;
  bool right_pad_contact = false;
  Eigen::Vector3d p_world_grasp_point = Eigen::Vector3d::Zero();  // valid when both pads touch
  bool object_on_table = false;                              // object touches the table
};

struct TaskEvents {
  bool grasped = false;
  bool grasp_done = false;         // latched: retire the grasp anchor
  bool grasp_success = false;      // latched
  bool released = false;           // latched
  bool placed = false;             // latched
  bool place_success = false;      // latched
  bool dropped = false;
  bool timed_out = false;
  bool done = false;
  bool grasp_done_now = false;     // true only on the step grasp_done became true
  double grasp_distance_m = -1;    // -1 until the pads first close on the object
  double place_distance_m = -1;    // -1 until placed
};

class TaskMonitor {
 public:
  // `rest_z_m`: world z of the object frame origin when the object rests on the table.
  void reset(const TaskAnchors& anchors, double rest_z_m, const TaskRules& rules = {});
  const TaskEvents& update(const TaskStepInput& in);
  const TaskEvents& events() const { return events_; }

 private:
  TaskAnchors anchors_;
  TaskRules rules_;
  double rest_z_m_ = 0;
  TaskEvents events_;
  bool touched_ = false;
  double held_since_s_ = -1;
  double resting_since_s_ = -1;
};

}  // namespace spacevla::sim_backend
