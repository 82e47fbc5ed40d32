#include "spacevla/sim_backend/task_input.hpp"

#include <algorithm>

#include "spacevla/projection/pose.hpp"

namespace spacevla::sim_backend {

namespace {

bool contains(const std::vector<int>& ids, int id) { return std::find(ids.begin(), ids.end(), id) != ids.end(); }

// Far enough back along the centre line to start outside any of the objects (the pot, the widest,
// is 0.26 m across), short of the wrist.
constexpr double kRayBack_m = 0.15;

}  // namespace

Eigen::Vector3d executed_grasp_point(const mjModel* m, const mjData* d, const TabletopIndices& idx,
                                     const Eigen::Vector3d& p_world_midpoint, const Eigen::Vector3d& z_world_tool) {
  const Eigen::Vector3d z_tool = z_world_tool.normalized();
  const Eigen::Vector3d start = p_world_midpoint - kRayBack_m * z_tool;
  const mjtNum pnt[3] = {start.x(), start.y(), start.z()};
  const mjtNum vec[3] = {z_tool.x(), z_tool.y(), z_tool.z()};
  const mjtNum distance = mj_rayMesh(m, d, idx.object_visual_geom, pnt, vec);
  if (distance < 0 || distance > 2 * kRayBack_m) return p_world_midpoint;
  return start + distance * z_tool;
}

TaskStepInput task_step_input(const mjModel* m, const mjData* d, const TabletopIndices& idx) {
  TaskStepInput in;
  in.time_s = d->time;
  const int body = idx.object_body;
  in.T_world_object = projection::make_pose(
      Eigen::Vector3d(d->xpos[3 * body], d->xpos[3 * body + 1], d->xpos[3 * body + 2]),
      Eigen::Quaterniond(d->xquat[4 * body], d->xquat[4 * body + 1], d->xquat[4 * body + 2], d->xquat[4 * body + 3]));
  const int c = idx.object_center_site;
  in.p_object_centre = Eigen::Vector3d(m->site_pos[3 * c], m->site_pos[3 * c + 1], m->site_pos[3 * c + 2]);
  in.v_world_object = Eigen::Vector3d(d->qvel[idx.object_dof], d->qvel[idx.object_dof + 1],
                                      d->qvel[idx.object_dof + 2]);  // free joint: world linear velocity
  Eigen::Vector3d pad_points[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  int pad_counts[2] = {0, 0};
  for (int i = 0; i < d->ncon; ++i) {
    const mjContact& con = d->contact[i];
    const bool object1 = contains(idx.object_collision_geoms, con.geom1);
    const bool object2 = contains(idx.object_collision_geoms, con.geom2);
    if (object1 == object2) continue;  // not the object, or two of its own geoms (never collide)
    const int other = object1 ? con.geom2 : con.geom1;
    for (int pad = 0; pad < 2; ++pad) {
      if (other == idx.robot.pad_geom[pad]) {
        pad_points[pad] += Eigen::Vector3d(con.pos[0], con.pos[1], con.pos[2]);
        ++pad_counts[pad];
      }
    }
    if (contains(idx.table_collision_geoms, other)) in.object_on_table = true;
  }
  in.left_pad_contact = pad_counts[0] > 0;
  in.right_pad_contact = pad_counts[1] > 0;
  if (in.left_pad_contact && in.right_pad_contact) {
    const Eigen::Vector3d midpoint = 0.5 * (pad_points[0] / pad_counts[0] + pad_points[1] / pad_counts[1]);
    const Eigen::Vector3d z_tool = site_pose(d, idx.robot.tcp_site).linear().col(2);  // into the part
    in.p_world_grasp_point = executed_grasp_point(m, d, idx, midpoint, z_tool);
  }
  return in;
}

}  // namespace spacevla::sim_backend
