// Cartesian controller for the UR3 + parallel gripper (assets/robots/ur3_robot.xml): executes ONE
// 7-DoF incremental action per control step (10 Hz) over the model's physics steps.
//
// Action (docs/DESIGN.md section 4): 7 values [dx dy dz droll dpitch dyaw gripper].
//   * dx dy dz: TCP translation in metres, in the WORLD frame.
//   * droll dpitch dyaw: rotation deltas in radians about the WORLD x, y and z axes, pivoting about
//     the TCP point (the rotation never moves the TCP position).
//   * gripper: width command in [0 = closed, 1 = open] (OpenVLA's convention), written straight to
//     the `gripper` actuator (pad gap = 0.085 m * gripper).
//
// Composition. The controller keeps a COMMANDED tool target T_world_tcpTarget (not the measured TCP
// pose, so servo sag and tracking errors do not accumulate step after step). One action updates it as
//     p_target <- p_target + clamp([dx dy dz])
//     R_target <- Rz(dyaw) * Ry(dpitch) * Rx(droll) * R_target
// i.e. extrinsic roll-pitch-yaw about the fixed world axes (roll first, then pitch, then yaw), left-
// multiplied onto the target orientation. A single pure yaw of a rotates the tool by a about world z.
//
// Limits (per component, applied before composition, reported in StepResult):
//   |dx|, |dy|, |dz|              <= max_translation_m (default 0.05 m per step, i.e. 0.5 m/s)
//   |droll|, |dpitch|, |dyaw|     <= max_rotation_rad  (default 0.25 rad per step, i.e. 2.5 rad/s)
// Accepted envelope (validate): |dx|, |dy|, |dz| <= 0.5 m, |droll|, |dpitch|, |dyaw| <= pi rad,
// gripper in [0, 1]. A component outside it, a non-finite one, or an action with other than 7
// components is rejected with std::invalid_argument naming the index, component and value
// ("action[6] (gripper) = 2 is outside [0, 1] ..."); nothing is changed then (mjData and the
// controller's own state are untouched; the episode goes on). Inside it, the per-step limits above
// clamp.
//
// Per control step:
//   1. validate, clamp, compose the new target (above);
//   2. damped-least-squares IK from the previous joint COMMAND q_cmd (not the measured qpos):
//        dq = J^T (J J^T + lambda^2 I)^-1 e,  e = [p_target - p(q); log(R_target R(q)^T)]
//      with J = [jacp; jacr] of the `tcp` site (mj_jacSite, world frame, arm columns only), evaluated
//      kinematically on a private scratch mjData (the episode's mjData is never used for IK);
//      lambda = ik_damping (0.02, units m ~ rad), at most ik_max_iterations (10) iterations, stopping
//      when |e_pos| < 1e-6 m and |e_rot| < 1e-5 rad. Each iterate is clamped to the joint range minus
//      joint_limit_margin_rad. The UR3 has 6 joints for a 6-D task, so there is no null space to pull
//      toward a comfortable posture; the DLS damping keeps the solution bounded near singularities.
//   3. joint-speed limit: if some |q_new - q_cmd| exceeds max_joint_speed_fraction * rated speed *
//      control period, the whole step dq is scaled down uniformly (joint-space direction kept);
//   4. if the IK did not reach the target (workspace edge, joint limit, speed limit: residual above
//      reanchor_tolerance_*), the commanded target is re-anchored to the pose actually commanded,
//      FK(q_new), so an unreachable target does not wind up; StepResult says so;
//   5. servo targets: ctrl = q_cmd + g(q_cmd) / kp when gravity_feedforward is on (g = gravity torque of
//      the arm at q_cmd from mj_rne on the scratch data, kp = the position servo gain), which cancels
//      the P-only servos' sag (up to ~0.003 rad) so the measured pose matches the commanded one; the
//      arm ctrl is ramped LINEARLY from the previous step's ctrl to the new one over the N substeps
//      (N = round(control_period_s / timestep) = 50 at 0.002 s), one mj_step per substep, plus (when
//      velocity_feedforward is on) damping * (q_new - q_cmd) / control_period_s / kp: the joint
//      damping resists the ramp's velocity, and without this term the arm trails the ramp by
//      damping * velocity / kp (9 ms of motion at the shoulder: ~3 mm at 0.35 m/s), a lag that
//      changes whenever the speed does, so a step's motion differed from its action by up to 3 mm.
//      With it the tcp ends each step where the step commanded (label == motion, tests/sim_backend).
//
// Threading: one controller per mjData, not thread-safe. step() does not allocate.
#pragma once

#include "spacevla/sim_backend/ur3_model.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <mujoco/mujoco.h>

#include "spacevla/policy/action.hpp"

#include <array>
#include <cstddef>
#include <vector>

namespace spacevla::sim_backend {

// The action and its accepted envelope are shared with the policy side (MuJoCo-free).
inline constexpr std::size_t kActionSize = policy::kActionSize;  // [dx dy dz droll dpitch dyaw gripper]
using Action = policy::Action;

// An action's pose delta applied to a tool pose, as the controller composes its target (above):
// translation added in the world frame, Rz(dyaw) Ry(dpitch) Rx(droll) left-multiplied (about the tcp,
// which stays put). The gripper component is ignored. The one place of the action convention.
Eigen::Isometry3d compose_action(const Eigen::Isometry3d& T_world_tcp, const Action& action);

struct CartesianControllerConfig {
  double control_period_s = 0.1;     // 10 Hz: one action per 0.1 s of simulated time
  double max_translation_m = 0.05;   // per component, per step
  double max_rotation_rad = 0.25;    // per component, per step
  double ik_damping = 0.02;          // lambda of the damped least squares
  int ik_max_iterations = 10;        // per control step
  double ik_tolerance_m = 1e-6;      // stop iterating below both tolerances
  double ik_tolerance_rad = 1e-5;
  double reanchor_tolerance_m = 1e-3;    // residual above this: target re-anchored to FK(q_cmd)
  double reanchor_tolerance_rad = 1e-2;
  double joint_limit_margin_rad = 0.01;  // kept clear of the MJCF joint range
  double max_joint_speed_fraction = 0.8;  // of kUr3MaxSpeed
  bool gravity_feedforward = true;        // ctrl = q_cmd + g(q_cmd)/kp (cancels servo sag)
  bool velocity_feedforward = true;       // ctrl += damping * dq/dt / kp (cancels the damping lag)
};

struct StepResult {
  Action applied{};                        // the action after clamping
  std::array<bool, kActionSize> clamped_component{};
  bool clamped = false;                    // any component clamped
  int ik_iterations = 0;
  double ik_position_error_m = 0.0;        // residual |p_target - p(q_cmd)| before re-anchoring
  double ik_rotation_error_rad = 0.0;
  bool speed_limited = false;              // the joint step was scaled down
  bool target_reanchored = false;          // target was unreachable this step; now FK(q_cmd)
  // FK of the new joint command: where the step sends the tcp (the servos end the step there).
  Eigen::Isometry3d T_world_tcpCommand = Eigen::Isometry3d::Identity();

  // The action is the motion that follows: nothing clamped, joint-speed scaled or re-anchored (what
  // the expert commands, and what every step of a kept demonstration must be).
  bool executed_as_given() const { return !clamped && !speed_limited && !target_reanchored; }
};

class CartesianController {
 public:
  // Non-owning: model and data must outlive the controller. Calls reset().
  CartesianController(const mjModel* m, mjData* d, CartesianControllerConfig config = {});
  explicit CartesianController(Ur3Model& ur3, CartesianControllerConfig config = {});
  ~CartesianController();
  CartesianController(const CartesianController&) = delete;
  CartesianController& operator=(const CartesianController&) = delete;

  // Adopts the current arm qpos as the joint command q_cmd and FK(q_cmd) as the commanded TCP
  // target; the ramp starts from the servo targets for q_cmd (with feed-forward). Does not touch
  // mjData. Call after placing the robot (e.g. at kUr3HomeQ) and at each episode start.
  void reset();

  // Executes one action: throws std::invalid_argument (state untouched) on a wrong length or a
  // non-finite component; otherwise advances the simulation by control_period_s.
  StepResult step(const double* action, std::size_t n);
  StepResult step(const std::vector<double>& action) { return step(action.data(), action.size()); }
  StepResult step(const Action& action) { return step(action.data(), action.size()); }

  // What step() would do with this action from the current state (clamping, IK residual, speed
  // limit, re-anchoring), without doing it: mjData and the controller's state are untouched. Lets a
  // demonstrator command only what the controller executes within one step. Throws as step() would.
  StepResult preview(const double* action, std::size_t n) const;
  StepResult preview(const Action& action) const { return preview(action.data(), action.size()); }

  // Throws std::invalid_argument as step() would; returns nothing.
  static void validate(const double* action, std::size_t n);

  const Eigen::Isometry3d& T_world_tcpTarget() const { return T_world_tcpTarget_; }
  const Eigen::Isometry3d& T_world_tcpCommand() const { return T_world_tcpCommand_; }  // FK(q_cmd)
  const JointVector& q_cmd() const { return q_cmd_; }
  int substeps() const { return substeps_; }
  const CartesianControllerConfig& config() const { return config_; }

 private:
  struct Plan {  // steps 1-4 of one action
    StepResult result;
    JointVector q{};                                            // the new joint command
    Eigen::Isometry3d T_world_tcpTarget = Eigen::Isometry3d::Identity();  // the target to commit
  };
  Plan plan(const double* action, std::size_t n) const;
  // The scratch data is a cache: const methods may use it.
  Eigen::Isometry3d fk_tcp(const JointVector& q) const;       // on the scratch data
  JointVector servo_targets(const JointVector& q) const;      // q + gravity feed-forward, in ctrl range
  void load_scratch(const JointVector& q) const;              // scratch qpos = d qpos with arm = q

  const mjModel* m_;
  mjData* d_;
  CartesianControllerConfig config_;
  Ur3Indices idx_;
  int substeps_ = 0;
  mjData* scratch_ = nullptr;  // owned; kinematics for IK and feed-forward
  mutable std::vector<mjtNum> jacp_, jacr_, bias_;
  std::array<double, 6> q_lo_{}, q_hi_{}, kp_{}, damping_{}, ctrl_lo_{}, ctrl_hi_{};

  JointVector q_cmd_{};
  JointVector ctrl_prev_{};
  Eigen::Isometry3d T_world_tcpTarget_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_world_tcpCommand_ = Eigen::Isometry3d::Identity();
};

}  // namespace spacevla::sim_backend
