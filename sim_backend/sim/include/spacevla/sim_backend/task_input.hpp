// What the task monitor (task_monitor.hpp) needs from one MuJoCo state: the object's pose, centre
// and velocity, which pads touch it, whether it touches the table, and the executed grasp point.
// The one place contacts are read for the task rules (the Simulator, the expert's test and any
// other episode runner call it), so every runner scores episodes the same way.
//
// Executed grasp point: the pads' contact midpoint (each pad's contacts averaged) moved along the
// tool's z axis (tcp site, the gripper's centre line) to where that line ENTERS the object's visual
// mesh, i.e. the mesh the anchor server ray-casts and users click on. If the line misses the mesh
// (a pinch at an edge), the midpoint itself is used.
#pragma once

#include <mujoco/mujoco.h>

#include "spacevla/sim_backend/tabletop.hpp"
#include "spacevla/sim_backend/task_monitor.hpp"

namespace spacevla::sim_backend {

// d must have been through mj_forward / mj_step (contacts, xpos, xmat current).
TaskStepInput task_step_input(const mjModel* m, const mjData* d, const TabletopIndices& idx);

// Where the line through p_world_midpoint along z_world_tool (the tool's z, pointing into the part)
// enters the object's visual mesh; p_world_midpoint when it misses.
Eigen::Vector3d executed_grasp_point(const mjModel* m, const mjData* d, const TabletopIndices& idx,
                                     const Eigen::Vector3d& p_world_midpoint, const Eigen::Vector3d& z_world_tool);

}  // namespace spacevla::sim_backend
