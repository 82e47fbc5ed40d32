#include "spacevla/sim_backend/task_monitor.hpp"

namespace spacevla::sim_backend {

void TaskMonitor::reset(const TaskAnchors& anchors, double rest_z_m, const TaskRules& rules) {
  anchors_ = anchors;
  rules_ = rules;
  rest_z_m_ = rest_z_m;
  events_ = TaskEvents{};
  touched_ = false;
  held_since_s_ = -1;
  resting_since_s_ = -1;
}

const TaskEvents& TaskMonitor::update(const TaskStepInput& in) {
  TaskEvents& e = events_;
  e.grasp_done_now = false;
  if (e.done) return e;
  const bool both_pads = in.left_pad_contact && in.right_pad_contact;
  const Eigen::Vector3d p_world_centre = in.T_world_object * in.p_object_centre;

  // The grasp point when the pads first close on the object, remembered in the object's frame.
  if (both_pads && !touched_) {
    touched_ = true;
    const Eigen::Vector3d p_object = in.T_world_object.inverse() * in.p_world_grasp_point;
    e.grasp_distance_m = (p_object - anchors_.p_object_grasp).norm();
  }

  const bool lifted = in.T_world_object.translation().z() - rest_z_m_ >= rules_.lift_height_m;
  e.grasped = both_pads && lifted;
  if (!e.grasp_done) {
    if (e.grasped) {
      if (held_since_s_ < 0) held_since_s_ = in.time_s;
      if (in.time_s - held_since_s_ >= rules_.grasp_stable_s) {
        e.grasp_done = e.grasp_done_now = true;
        e.grasp_success = e.grasp_distance_m >= 0 &&
                          e.grasp_distance_m <= anchors_.grasp_radius_m + rules_.grasp_region_slack_m;
      }
    } else {
      held_since_s_ = -1;
    }
  } else if (!e.released && !in.left_pad_contact && !in.right_pad_contact) {
    e.released = true;
  }

  if (e.released && !e.placed) {
    const bool resting = in.object_on_table && in.v_world_object.norm() < rules_.rest_speed_mps;
    if (resting) {
      if (resting_since_s_ < 0) resting_since_s_ = in.time_s;
      if (in.time_s - resting_since_s_ >= rules_.place_stable_s) {
        e.placed = true;
        e.place_distance_m = (p_world_centre - anchors_.p_world_place).head<2>().norm();
        e.place_success = e.grasp_success && e.place_distance_m <= anchors_.place_radius_m;
      }
    } else {
      resting_since_s_ = -1;
    }
  }

  const bool off_footprint = p_world_centre.x() < rules_.table_x_min_m || p_world_centre.x() > rules_.table_x_max_m ||
                             p_world_centre.y() < rules_.table_y_min_m || p_world_centre.y() > rules_.table_y_max_m;
  e.dropped = in.T_world_object.translation().z() < rest_z_m_ - rules_.drop_depth_m || off_footprint;
  e.timed_out = in.time_s >= rules_.time_limit_s - 1e-6;
  e.done = e.placed || e.dropped || e.timed_out;
  return e;
}

}  // namespace spacevla::sim_backend
