#include "spacevla/sim_backend/cartesian_controller.hpp"

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

namespace spacevla::sim_backend {

namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

std::string format_value(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

// World-frame rotation vector w with R_target = exp([w]) * R_current.
Eigen::Vector3d rotation_error(const Eigen::Matrix3d& R_target, const Eigen::Matrix3d& R_current) {
  const Eigen::AngleAxisd aa(R_target * R_current.transpose());
  return aa.angle() * aa.axis();
}

}  // namespace

Eigen::Isometry3d compose_action(const Eigen::Isometry3d& T_world_tcp, const Action& a) {
  const Eigen::Matrix3d R_delta = (Eigen::AngleAxisd(a[5], Eigen::Vector3d::UnitZ()) *
                                   Eigen::AngleAxisd(a[4], Eigen::Vector3d::UnitY()) *
                                   Eigen::AngleAxisd(a[3], Eigen::Vector3d::UnitX()))
                                      .toRotationMatrix();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  // Re-orthonormalised so repeated products do not drift.
  T.linear() = Eigen::Quaterniond(R_delta * T_world_tcp.linear()).normalized().toRotationMatrix();
  T.translation() = T_world_tcp.translation() + Eigen::Vector3d(a[0], a[1], a[2]);
  return T;
}

void CartesianController::validate(const double* action, std::size_t n) {
  // The envelope and its messages live with the action itself (policy/action.hpp): whoever checks an
  // action, the simulator or a policy server, says the same thing.
  if (std::string err = policy::action_error(action, n); !err.empty()) throw std::invalid_argument(err);
}

CartesianController::CartesianController(Ur3Model& ur3, CartesianControllerConfig config)
    : CartesianController(ur3.model(), ur3.data(), config) {}

CartesianController::CartesianController(const mjModel* m, mjData* d, CartesianControllerConfig config)
    : m_(m), d_(d), config_(config) {
  if (!m_ || !d_) throw std::invalid_argument("CartesianController: model and data must not be null");
  if (!(config_.control_period_s > 0) || !(config_.max_translation_m >= 0) ||
      !(config_.max_rotation_rad >= 0) || !(config_.ik_damping >= 0) || config_.ik_max_iterations < 1 ||
      !(config_.max_joint_speed_fraction > 0))
    throw std::invalid_argument(
        "CartesianController: config needs control_period_s > 0, limits >= 0, ik_damping >= 0, "
        "ik_max_iterations >= 1, max_joint_speed_fraction > 0");
  idx_ = Ur3Indices::find(m_);
  substeps_ = static_cast<int>(std::lround(config_.control_period_s / m_->opt.timestep));
  if (substeps_ < 1)
    throw std::invalid_argument("CartesianController: control_period_s " +
                                format_value(config_.control_period_s) + " is shorter than the timestep " +
                                format_value(m_->opt.timestep));
  for (int i = 0; i < 6; ++i) {
    const int j = idx_.arm_joint[i];
    const int a = idx_.arm_actuator[i];
    if (m_->jnt_limited[j]) {
      q_lo_[i] = m_->jnt_range[2 * j] + config_.joint_limit_margin_rad;
      q_hi_[i] = m_->jnt_range[2 * j + 1] - config_.joint_limit_margin_rad;
    } else {
      q_lo_[i] = -1e10;
      q_hi_[i] = 1e10;
    }
    kp_[i] = m_->actuator_gainprm[a * mjNGAIN];
    // What resists a joint's velocity: its passive damping and the servo's derivative gain.
    damping_[i] = m_->dof_damping[idx_.arm_dof[i]] - m_->actuator_biasprm[a * mjNBIAS + 2];
    if (!(kp_[i] > 0))
      throw std::invalid_argument(std::string("CartesianController: actuator '") + kArmActuatorNames[i] +
                                  "' is not a position servo with kp > 0");
    if (m_->actuator_ctrllimited[a]) {
      ctrl_lo_[i] = m_->actuator_ctrlrange[2 * a];
      ctrl_hi_[i] = m_->actuator_ctrlrange[2 * a + 1];
    } else {
      ctrl_lo_[i] = -1e10;
      ctrl_hi_[i] = 1e10;
    }
  }
  scratch_ = mj_makeData(m_);
  if (!scratch_) throw std::runtime_error("CartesianController: cannot allocate scratch mjData");
  jacp_.assign(3 * static_cast<std::size_t>(m_->nv), 0.0);
  jacr_.assign(3 * static_cast<std::size_t>(m_->nv), 0.0);
  bias_.assign(static_cast<std::size_t>(m_->nv), 0.0);
  reset();
}

CartesianController::~CartesianController() { mj_deleteData(scratch_); }

void CartesianController::load_scratch(const JointVector& q) const {
  std::copy(d_->qpos, d_->qpos + m_->nq, scratch_->qpos);
  for (int i = 0; i < 6; ++i) scratch_->qpos[idx_.arm_qpos[i]] = q[i];
  mj_kinematics(m_, scratch_);
  mj_comPos(m_, scratch_);
}

Eigen::Isometry3d CartesianController::fk_tcp(const JointVector& q) const {
  load_scratch(q);
  return site_pose(scratch_, idx_.tcp_site);
}

JointVector CartesianController::servo_targets(const JointVector& q) const {
  JointVector c = q;
  if (config_.gravity_feedforward) {
    load_scratch(q);  // scratch qvel stays zero: mj_rne gives the gravity torques only
    mj_comVel(m_, scratch_);
    mj_rne(m_, scratch_, 0, bias_.data());
    for (int i = 0; i < 6; ++i) c[i] += bias_[idx_.arm_dof[i]] / kp_[i];
  }
  for (int i = 0; i < 6; ++i) c[i] = std::clamp(c[i], ctrl_lo_[i], ctrl_hi_[i]);
  return c;
}

void CartesianController::reset() {
  for (int i = 0; i < 6; ++i) q_cmd_[i] = std::clamp(d_->qpos[idx_.arm_qpos[i]], q_lo_[i], q_hi_[i]);
  T_world_tcpTarget_ = fk_tcp(q_cmd_);
  T_world_tcpCommand_ = T_world_tcpTarget_;
  ctrl_prev_ = servo_targets(q_cmd_);
}

CartesianController::Plan CartesianController::plan(const double* action, std::size_t n) const {
  validate(action, n);  // throws before anything changes

  Plan plan;
  StepResult& r = plan.result;
  JointVector& q = plan.q;
  // 1. clamp and compose the commanded target.
  for (std::size_t i = 0; i < kActionSize; ++i) {
    double lo, hi;
    if (i < 3) {
      lo = -config_.max_translation_m;
      hi = config_.max_translation_m;
    } else if (i < 6) {
      lo = -config_.max_rotation_rad;
      hi = config_.max_rotation_rad;
    } else {
      lo = 0.0;
      hi = 1.0;
    }
    r.applied[i] = std::clamp(action[i], lo, hi);
    r.clamped_component[i] = r.applied[i] != action[i];
    r.clamped = r.clamped || r.clamped_component[i];
  }
  const Eigen::Isometry3d T_target = compose_action(T_world_tcpTarget_, r.applied);
  const Eigen::Vector3d p_target = T_target.translation();
  const Eigen::Matrix3d R_target = T_target.linear();

  // 2. damped least squares IK from the previous command.
  q = q_cmd_;
  const double lambda2 = config_.ik_damping * config_.ik_damping;
  Vector6d e;
  Eigen::Matrix<double, 6, 6> J;
  auto residual = [&](const JointVector& qq) {
    const Eigen::Isometry3d T = fk_tcp(qq);  // leaves scratch kinematics at qq
    e.head<3>() = p_target - T.translation();
    e.tail<3>() = rotation_error(R_target, T.linear());
  };
  residual(q);
  for (int it = 0; it < config_.ik_max_iterations; ++it) {
    if (e.head<3>().norm() < config_.ik_tolerance_m && e.tail<3>().norm() < config_.ik_tolerance_rad) break;
    mj_jacSite(m_, scratch_, jacp_.data(), jacr_.data(), idx_.tcp_site);
    for (int i = 0; i < 6; ++i) {
      const int dof = idx_.arm_dof[i];
      for (int k = 0; k < 3; ++k) {
        J(k, i) = jacp_[k * m_->nv + dof];
        J(3 + k, i) = jacr_[k * m_->nv + dof];
      }
    }
    const Matrix6d A = J * J.transpose() + lambda2 * Matrix6d::Identity();
    const Vector6d dq = J.transpose() * A.ldlt().solve(e);
    for (int i = 0; i < 6; ++i) q[i] = std::clamp(q[i] + dq[i], q_lo_[i], q_hi_[i]);
    ++r.ik_iterations;
    residual(q);
  }

  // 3. joint-speed limit: scale the whole joint step uniformly.
  double scale = 1.0;
  for (int i = 0; i < 6; ++i) {
    const double max_dq = config_.max_joint_speed_fraction * kUr3MaxSpeed[i] * config_.control_period_s;
    const double dq = std::abs(q[i] - q_cmd_[i]);
    if (dq > max_dq) scale = std::min(scale, max_dq / dq);
  }
  if (scale < 1.0) {
    r.speed_limited = true;
    for (int i = 0; i < 6; ++i) q[i] = q_cmd_[i] + scale * (q[i] - q_cmd_[i]);
    residual(q);
  }
  r.ik_position_error_m = e.head<3>().norm();
  r.ik_rotation_error_rad = e.tail<3>().norm();

  // 4. the target to commit, re-anchored to what is commanded when it was not reached.
  if (r.ik_position_error_m > config_.reanchor_tolerance_m ||
      r.ik_rotation_error_rad > config_.reanchor_tolerance_rad) {
    r.target_reanchored = true;
    plan.T_world_tcpTarget = fk_tcp(q);
  } else {
    plan.T_world_tcpTarget = T_target;
  }
  r.T_world_tcpCommand = fk_tcp(q);
  return plan;
}

StepResult CartesianController::preview(const double* action, std::size_t n) const { return plan(action, n).result; }

StepResult CartesianController::step(const double* action, std::size_t n) {
  const Plan plan = this->plan(action, n);  // throws before anything changes
  const JointVector& q = plan.q;
  T_world_tcpTarget_ = plan.T_world_tcpTarget;

  // 5. smooth servo targets over the substeps, plus the damping feed-forward of this step's joint
  // velocity (constant over the step).
  const JointVector ctrl_new = servo_targets(q);
  JointVector ctrl_velocity{};
  if (config_.velocity_feedforward)
    for (int i = 0; i < 6; ++i)
      ctrl_velocity[i] = damping_[i] * (q[i] - q_cmd_[i]) / config_.control_period_s / kp_[i];
  d_->ctrl[idx_.gripper_actuator] = plan.result.applied[6];
  for (int s = 1; s <= substeps_; ++s) {
    const double a = static_cast<double>(s) / substeps_;
    for (int i = 0; i < 6; ++i)
      d_->ctrl[idx_.arm_actuator[i]] =
          std::clamp(ctrl_prev_[i] + a * (ctrl_new[i] - ctrl_prev_[i]) + ctrl_velocity[i], ctrl_lo_[i], ctrl_hi_[i]);
    mj_step(m_, d_);
  }
  ctrl_prev_ = ctrl_new;
  q_cmd_ = q;
  T_world_tcpCommand_ = plan.result.T_world_tcpCommand;
  return plan.result;
}

}  // namespace spacevla::sim_backend
