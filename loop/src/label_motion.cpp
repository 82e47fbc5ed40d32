#include "spacevla/loop/label_motion.hpp"

#include <algorithm>

namespace spacevla::loop {

using sim_backend::compose_action;

LabelMotionError label_motion_error(const Eigen::Isometry3d& T_before, const Action& a, const Eigen::Isometry3d& T_after) {
  const Eigen::Isometry3d T_label = compose_action(T_before, a);
  LabelMotionError e;
  e.translation_m = (T_label.translation() - T_after.translation()).norm();
  e.rotation_rad = Eigen::AngleAxisd(T_label.linear().transpose() * T_after.linear()).angle();
  return e;
}

void LabelMotionTracker::add(const Eigen::Isometry3d& T_before, const Action& a, const Eigen::Isometry3d& T_after) {
  if (translation_m_.empty()) p_start_ = T_before.translation();
  const LabelMotionError e = label_motion_error(T_before, a, T_after);
  translation_m_.push_back(e.translation_m);
  rotation_rad_.push_back(e.rotation_rad);
  label_sum_ += Eigen::Vector3d(a[0], a[1], a[2]);
  max_drift_m_ = std::max(max_drift_m_, (label_sum_ - (T_after.translation() - p_start_)).norm());
}

}  // namespace spacevla::loop
