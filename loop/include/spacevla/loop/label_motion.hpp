// Label vs motion: how far a recorded action's pose delta [dx dy dz droll dpitch dyaw] is from the
// tcp motion that actually followed it (measured tcp at step t -> step t + 1), in the controller's
// composition (cartesian_controller.hpp, compose_action): a label that a policy copies must reproduce
// the expert's motion, step by step and summed over the episode.
//
//   translation error   |a[0:3] - (p_{t+1} - p_t)|                             (m)
//   rotation error      angle of R_label^T * (R_{t+1} R_t^T), R_label = Rz Ry Rx  (rad)
//   drift               max over t of |sum_{k<t} a_k[0:3] - (p_t - p_0)|         (m)
#pragma once

#include <Eigen/Geometry>

#include <vector>

#include "spacevla/sim_backend/cartesian_controller.hpp"

namespace spacevla::loop {

using sim_backend::Action;

struct LabelMotionError {
  double translation_m = 0;
  double rotation_rad = 0;
};

LabelMotionError label_motion_error(const Eigen::Isometry3d& T_world_tcpBefore, const Action& action,
                                    const Eigen::Isometry3d& T_world_tcpAfter);

// One episode's steps, in order.
class LabelMotionTracker {
 public:
  void add(const Eigen::Isometry3d& T_world_tcpBefore, const Action& action, const Eigen::Isometry3d& T_world_tcpAfter);

  const std::vector<double>& translation_errors_m() const { return translation_m_; }
  const std::vector<double>& rotation_errors_rad() const { return rotation_rad_; }
  double max_drift_m() const { return max_drift_m_; }

 private:
  std::vector<double> translation_m_, rotation_rad_;
  Eigen::Vector3d p_start_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d label_sum_ = Eigen::Vector3d::Zero();
  double max_drift_m_ = 0;
};

}  // namespace spacevla::loop
