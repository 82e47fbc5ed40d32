// Tests of the Cartesian controller on the stand-alone UR3 (assets/robots/ur3.xml): world-frame
// translation and rotation steps measured on the simulated tcp site, clamping, input validation,
// gripper, joint limits and determinism.
#include "spacevla/sim_backend/cartesian_controller.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace sb = spacevla::sim_backend;

namespace {

const std::string kUr3Path = std::string(SPACEVLA_ASSETS_DIR) + "/robots/ur3.xml";

// The robot at kUr3HomeQ, gripper open, controller reset and settled for 0.5 s with zero actions.
struct HomeRig {
  sb::Ur3Model ur3{kUr3Path};
  std::unique_ptr<sb::CartesianController> ctrl;

  explicit HomeRig(sb::CartesianControllerConfig config = {}) {
    ur3.set_arm_qpos(sb::kUr3HomeQ);
    ur3.set_arm_ctrl(sb::kUr3HomeQ);
    ur3.set_gripper_ctrl(1.0);
    ur3.forward();
    ctrl = std::make_unique<sb::CartesianController>(ur3, config);
    for (int i = 0; i < 5; ++i) ctrl->step(sb::Action{0, 0, 0, 0, 0, 0, 1});
  }
  Eigen::Isometry3d tcp() const { return ur3.tcp_pose(); }
};

double rotation_angle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

struct TranslationCase {
  int axis;     // 0 x, 1 y, 2 z
  double sign;  // +1 or -1
};

class TranslationSteps : public testing::TestWithParam<TranslationCase> {};

}  // namespace

// (1), (2): ten steps of 0.01 m along one world axis move the measured tcp by 0.10 m along it.
TEST_P(TranslationSteps, TenCentimetreStepsMoveTheTcpAlongTheWorldAxis) {
  const TranslationCase c = GetParam();
  HomeRig rig;
  const Eigen::Isometry3d before = rig.tcp();
  sb::Action a{0, 0, 0, 0, 0, 0, 1};
  a[c.axis] = 0.01 * c.sign;
  for (int i = 0; i < 10; ++i) {
    const sb::StepResult r = rig.ctrl->step(a);
    EXPECT_FALSE(r.clamped);
    EXPECT_FALSE(r.target_reanchored);
  }
  const Eigen::Isometry3d after = rig.tcp();
  const Eigen::Vector3d d = after.translation() - before.translation();
  const double along = c.sign * d[c.axis];
  Eigen::Vector3d off = d;
  off[c.axis] = 0.0;
  const double rot = rotation_angle(before.linear(), after.linear());
  std::printf("axis %d sign %+.0f: along %.5f m, off-axis %.5f m, rotation %.5f rad\n", c.axis, c.sign, along,
              off.norm(), rot);
  EXPECT_NEAR(along, 0.10, 0.005);
  EXPECT_LT(off.norm(), 0.003);
  EXPECT_LT(rot, 0.02);
  // The commanded target accumulates the actions exactly (no measured-pose feedback).
  const Eigen::Vector3d target_d = rig.ctrl->T_world_tcpTarget().translation() - before.translation();
  EXPECT_NEAR(c.sign * target_d[c.axis], 0.10, 0.002);
}

INSTANTIATE_TEST_SUITE_P(WorldAxes, TranslationSteps,
                         testing::Values(TranslationCase{0, +1}, TranslationCase{1, +1}, TranslationCase{2, +1},
                                         TranslationCase{0, -1}, TranslationCase{1, -1},
                                         TranslationCase{2, -1}));

// (3): five yaw steps of 0.1 rad rotate the tool by 0.5 rad about the world z axis, in place.
TEST(CartesianController, YawStepsRotateAboutWorldZInPlace) {
  HomeRig rig;
  const Eigen::Isometry3d before = rig.tcp();
  for (int i = 0; i < 5; ++i) EXPECT_FALSE(rig.ctrl->step(sb::Action{0, 0, 0, 0, 0, 0.1, 1}).clamped);
  const Eigen::Isometry3d after = rig.tcp();
  // World-frame relative rotation: R_after = R_rel * R_before.
  const Eigen::AngleAxisd rel(after.linear() * before.linear().transpose());
  const double yaw = rel.angle() * rel.axis().z();
  const double drift = (after.translation() - before.translation()).norm();
  std::printf("yaw %.5f rad (axis %.4f %.4f %.4f), position drift %.5f m\n", yaw, rel.axis().x(),
              rel.axis().y(), rel.axis().z(), drift);
  EXPECT_NEAR(yaw, 0.5, 0.03);
  EXPECT_GT(std::abs(rel.axis().z()), 0.99);
  EXPECT_LT(drift, 0.005);
}

// Roll about world x from the tool-down home pose: also about the world axis, not the tool axis.
TEST(CartesianController, RollStepsRotateAboutWorldX) {
  HomeRig rig;
  const Eigen::Isometry3d before = rig.tcp();
  for (int i = 0; i < 3; ++i) rig.ctrl->step(sb::Action{0, 0, 0, 0.1, 0, 0, 1});
  const Eigen::Isometry3d after = rig.tcp();
  const Eigen::AngleAxisd rel(after.linear() * before.linear().transpose());
  const double roll = rel.angle() * rel.axis().x();
  const double drift = (after.translation() - before.translation()).norm();
  std::printf("roll %.5f rad (axis %.4f %.4f %.4f), position drift %.5f m\n", roll, rel.axis().x(),
              rel.axis().y(), rel.axis().z(), drift);
  EXPECT_NEAR(roll, 0.3, 0.03);
  EXPECT_GT(std::abs(rel.axis().x()), 0.99);
  EXPECT_LT(drift, 0.005);
}

// (4): components past the per-step limits (within the accepted envelope) are clamped and reported.
TEST(CartesianController, ClampsOversizedActionsAndSaysSo) {
  HomeRig rig;
  const Eigen::Vector3d before = rig.tcp().translation();
  const sb::StepResult r = rig.ctrl->step(sb::Action{0.4, 0, 0, 0, 0, 0, 1});
  EXPECT_TRUE(r.clamped);
  EXPECT_TRUE(r.clamped_component[0]);
  for (int i = 1; i < 7; ++i) EXPECT_FALSE(r.clamped_component[i]) << i;
  EXPECT_DOUBLE_EQ(r.applied[0], 0.05);
  const double moved_now = (rig.tcp().translation() - before).norm();
  rig.ctrl->step(sb::Action{0, 0, 0, 0, 0, 0, 1});  // settle: no further travel
  const double moved_settled = (rig.tcp().translation() - before).norm();
  std::printf("dx = 0.4 clamped to %.3f: moved %.5f m at step end, %.5f m settled\n", r.applied[0], moved_now,
              moved_settled);
  EXPECT_LE(moved_now, 0.055);
  EXPECT_LE(moved_settled, 0.055);
  EXPECT_GE(moved_settled, 0.045);

  const sb::StepResult r2 = rig.ctrl->step(sb::Action{0, -0.2, 0, 0, -3.0, 0, 1.0});
  EXPECT_TRUE(r2.clamped);
  EXPECT_TRUE(r2.clamped_component[1]);
  EXPECT_TRUE(r2.clamped_component[4]);
  EXPECT_FALSE(r2.clamped_component[6]);
  EXPECT_DOUBLE_EQ(r2.applied[1], -0.05);
  EXPECT_DOUBLE_EQ(r2.applied[4], -0.25);
  EXPECT_DOUBLE_EQ(r2.applied[6], 1.0);
  const sb::StepResult r4 = rig.ctrl->step(sb::Action{0.05, -0.05, 0, 0.25, 0, -0.25, 0});
  EXPECT_FALSE(r4.clamped);  // the limits themselves are allowed
}

// (5): bad actions throw, name the component, and leave the episode untouched.
TEST(CartesianController, RejectsBadActionsWithoutTouchingTheEpisode) {
  HomeRig rig;
  const mjModel* m = rig.ur3.model();
  const mjData* d = rig.ur3.data();
  const std::vector<mjtNum> qpos(d->qpos, d->qpos + m->nq);
  const std::vector<mjtNum> qvel(d->qvel, d->qvel + m->nv);
  const std::vector<mjtNum> ctrl(d->ctrl, d->ctrl + m->nu);
  const double time = d->time;
  const Eigen::Isometry3d target = rig.ctrl->T_world_tcpTarget();
  const sb::JointVector q_cmd = rig.ctrl->q_cmd();

  struct Bad {
    std::vector<double> action;
    std::string expect;  // substring of the message
  };
  const double nan = std::nan("");
  const double inf = HUGE_VAL;
  const std::vector<Bad> bad = {
      {{0, 0, 0, nan, 0, 0, 1}, "action[3] = nan is not finite"},
      {{inf, 0, 0, 0, 0, 0, 1}, "action[0] = inf is not finite"},
      {{0, 0, 0, 0, 0, -inf, 1}, "action[5] = -inf is not finite"},
      {{0, 0, 0, 0, 0, 0, nan}, "action[6] = nan is not finite"},
      // Outside the accepted envelope: rejected, not clamped away.
      {{0, 0, 0, 0, 0, 0, 1.5}, "action[6] (gripper) = 1.5 is outside [0, 1]"},
      {{0, 0, 0, 0, 0, 0, -0.5}, "action[6] (gripper) = -0.5 is outside [0, 1]"},
      {{1e30, 0, 0, 0, 0, 0, 1}, "action[0] (dx) = 1e+30 is outside [-0.5, 0.5] m"},
      {{0, 0, -0.6, 0, 0, 0, 1}, "action[2] (dz) = -0.6 is outside [-0.5, 0.5] m"},
      {{0, 0, 0, 0, 3.2, 0, 1}, "action[4] (dpitch) = 3.2 is outside [-3.14159, 3.14159] rad"},
      {{0, 0, 0.01, 0, 0, 0}, "action[6] is missing"},
      {{0, 0, 0.01, 0, 0, 0, 1, 0.5}, "action[7] = 0.5 is extra"},
      {{}, "action[0] is missing"},
  };
  for (const Bad& b : bad) {
    try {
      rig.ctrl->step(b.action);
      ADD_FAILURE() << "no exception for " << b.expect;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(b.expect), std::string::npos) << e.what();
    }
    EXPECT_EQ(std::memcmp(qpos.data(), d->qpos, sizeof(mjtNum) * m->nq), 0) << b.expect;
    EXPECT_EQ(std::memcmp(qvel.data(), d->qvel, sizeof(mjtNum) * m->nv), 0) << b.expect;
    EXPECT_EQ(std::memcmp(ctrl.data(), d->ctrl, sizeof(mjtNum) * m->nu), 0) << b.expect;
    EXPECT_EQ(d->time, time) << b.expect;
    EXPECT_TRUE(rig.ctrl->T_world_tcpTarget().isApprox(target, 0.0)) << b.expect;
    EXPECT_EQ(rig.ctrl->q_cmd(), q_cmd) << b.expect;
  }
  // The episode goes on.
  rig.ctrl->step(sb::Action{0, 0, 0.01, 0, 0, 0, 1});
  EXPECT_NEAR(d->time, time + 0.1, 1e-9);
}

// (6): gripper 0 closes the pads, 1 opens them, without moving the tcp.
TEST(CartesianController, GripperComponentClosesAndOpensThePads) {
  HomeRig rig;
  const Eigen::Vector3d p0 = rig.tcp().translation();
  const double open0 = rig.ur3.pad_gap();
  for (int i = 0; i < 3; ++i) rig.ctrl->step(sb::Action{0, 0, 0, 0, 0, 0, 0});
  const double closed = rig.ur3.pad_gap();
  for (int i = 0; i < 3; ++i) rig.ctrl->step(sb::Action{0, 0, 0, 0, 0, 0, 1});
  const double open1 = rig.ur3.pad_gap();
  rig.ctrl->step(sb::Action{0, 0, 0, 0, 0, 0, 0.5});
  rig.ctrl->step(sb::Action{0, 0, 0, 0, 0, 0, 0.5});
  const double half = rig.ur3.pad_gap();
  const double drift = (rig.tcp().translation() - p0).norm();
  std::printf("pad gap: open %.5f, closed %.5f, reopened %.5f, half %.5f m; tcp drift %.5f m\n", open0, closed,
              open1, half, drift);
  EXPECT_NEAR(open0, sb::kGripperMaxWidth, 0.003);
  EXPECT_LT(closed, 0.003);
  EXPECT_NEAR(open1, sb::kGripperMaxWidth, 0.003);
  EXPECT_NEAR(half, 0.5 * sb::kGripperMaxWidth, 0.003);
  EXPECT_LT(drift, 0.002);
}

// Joint limits: winding the wrist past its range stops at the limit and re-anchors the target.
TEST(CartesianController, RespectsJointLimits) {
  HomeRig rig;
  const mjModel* m = rig.ur3.model();
  bool reanchored = false;
  for (int i = 0; i < 32; ++i)  // 8 rad of yaw, more than the 2 pi wrist range allows
    reanchored = rig.ctrl->step(sb::Action{0, 0, 0, 0, 0, 0.25, 1}).target_reanchored || reanchored;
  EXPECT_TRUE(reanchored);
  for (int i = 0; i < 6; ++i) {
    const int j = rig.ur3.indices().arm_joint[i];
    const double q = rig.ur3.data()->qpos[rig.ur3.indices().arm_qpos[i]];
    EXPECT_GE(rig.ctrl->q_cmd()[i], m->jnt_range[2 * j]) << i;
    EXPECT_LE(rig.ctrl->q_cmd()[i], m->jnt_range[2 * j + 1]) << i;
    EXPECT_GE(q, m->jnt_range[2 * j] - 0.01) << i;
    EXPECT_LE(q, m->jnt_range[2 * j + 1] + 0.01) << i;
  }
  // The target is where the robot is, so reversing works at once.
  const Eigen::Isometry3d before = rig.tcp();
  rig.ctrl->step(sb::Action{0, 0, 0, 0, 0, -0.1, 1});
  rig.ctrl->step(sb::Action{0, 0, 0, 0, 0, 0, 1});
  const Eigen::AngleAxisd rel(rig.tcp().linear() * before.linear().transpose());
  EXPECT_NEAR(rel.angle() * rel.axis().z(), -0.1, 0.02);
}

// (7): the same actions from the same state give bit-identical states.
TEST(CartesianController, IsDeterministic) {
  const std::vector<sb::Action> actions = {
      {0.01, 0, 0.02, 0, 0, 0.1, 1},  {0, -0.03, 0, 0.05, 0, 0, 1},  {0.02, 0.01, -0.01, 0, -0.1, 0, 0},
      {0, 0, 0.03, 0, 0, -0.2, 0},    {-0.04, 0.02, 0, 0.1, 0.1, 0, 0.5}, {0.5, 0, 0, 0, 0, 0, 1},
  };
  auto run = [&](std::vector<mjtNum>& qpos, std::vector<mjtNum>& qvel) {
    HomeRig rig;
    for (const auto& a : actions) rig.ctrl->step(a);
    const mjData* d = rig.ur3.data();
    qpos.assign(d->qpos, d->qpos + rig.ur3.model()->nq);
    qvel.assign(d->qvel, d->qvel + rig.ur3.model()->nv);
  };
  std::vector<mjtNum> qa, va, qb, vb;
  run(qa, va);
  run(qb, vb);
  ASSERT_EQ(qa.size(), qb.size());
  EXPECT_EQ(std::memcmp(qa.data(), qb.data(), sizeof(mjtNum) * qa.size()), 0);
  EXPECT_EQ(std::memcmp(va.data(), vb.data(), sizeof(mjtNum) * va.size()), 0);
}

TEST(CartesianController, FiftySubstepsPerAction) {
  HomeRig rig;
  EXPECT_EQ(rig.ctrl->substeps(), 50);
  const double t0 = rig.ur3.data()->time;
  rig.ctrl->step(sb::Action{0, 0, 0, 0, 0, 0, 1});
  EXPECT_NEAR(rig.ur3.data()->time - t0, 0.1, 1e-9);
}

// At rest the measured tcp sits on the commanded target: the gravity feed-forward cancels the
// P-only servos' sag (without it the arm hangs ~1 mm and a few mrad low).
TEST(CartesianController, MeasuredTcpSettlesOnTheCommandedTarget) {
  HomeRig rig;
  for (int i = 0; i < 5; ++i) rig.ctrl->step(sb::Action{0.01, -0.01, 0.02, 0, 0.05, 0, 1});
  for (int i = 0; i < 5; ++i) rig.ctrl->step(sb::Action{0, 0, 0, 0, 0, 0, 1});
  const Eigen::Isometry3d tcp = rig.tcp();
  const Eigen::Isometry3d& target = rig.ctrl->T_world_tcpTarget();
  const double dp = (tcp.translation() - target.translation()).norm();
  const double dr = rotation_angle(tcp.linear(), target.linear());
  std::printf("settled: |p - p_target| %.6f m, rotation %.6f rad\n", dp, dr);
  EXPECT_LT(dp, 2e-4);
  EXPECT_LT(dr, 1e-3);
}

namespace {
std::vector<std::array<mjtNum, 6>>* g_ctrl_log = nullptr;
int g_log_actuators[6] = {0, 1, 2, 3, 4, 5};
void log_ctrl(const mjModel*, mjData* d) {
  if (!g_ctrl_log) return;
  std::array<mjtNum, 6> c{};
  for (int i = 0; i < 6; ++i) c[i] = d->ctrl[g_log_actuators[i]];
  g_ctrl_log->push_back(c);
}
}  // namespace

// The servo targets ramp linearly over the 50 substeps (no jump that would shake a grasp loose).
TEST(CartesianController, ServoTargetsRampLinearlyOverTheSubsteps) {
  sb::CartesianControllerConfig config;
  config.velocity_feedforward = false;  // its constant offset is checked below
  HomeRig rig(config);
  for (int i = 0; i < 6; ++i) g_log_actuators[i] = rig.ur3.indices().arm_actuator[i];
  std::vector<std::array<mjtNum, 6>> log;
  std::array<mjtNum, 6> before{};
  for (int i = 0; i < 6; ++i) before[i] = rig.ur3.data()->ctrl[g_log_actuators[i]];
  g_ctrl_log = &log;
  mjcb_passive = log_ctrl;  // called inside every mj_step
  rig.ctrl->step(sb::Action{0.04, -0.03, 0.05, 0.1, 0, 0.2, 1});
  mjcb_passive = nullptr;
  g_ctrl_log = nullptr;
  ASSERT_EQ(log.size(), 50u);
  double max_increment_dev = 0.0, total = 0.0;
  for (int i = 0; i < 6; ++i) {
    const double inc = (log.back()[i] - before[i]) / 50.0;
    total = std::max(total, std::abs(log.back()[i] - before[i]));
    mjtNum prev = before[i];
    for (const auto& c : log) {
      max_increment_dev = std::max(max_increment_dev, std::abs((c[i] - prev) - inc));
      prev = c[i];
    }
  }
  std::printf("ramp: largest joint target change %.5f rad, max deviation from equal increments %.3g rad\n",
              total, max_increment_dev);
  EXPECT_GT(total, 0.05);
  EXPECT_LT(max_increment_dev, 1e-12);
}

// The step's motion is the step's action: with the damping feed-forward (and the servos' derivative
// gain, ur3_robot.xml) the measured tcp ends every control step on the commanded target, also when the
// speed changes from step to step (start, stop, reversal, a turn), so a recorded action is the motion
// that followed it. Without the feed-forward the arm trails by damping * velocity / kp.
TEST(CartesianController, TcpEndsEveryStepOnTheCommandedTarget) {
  std::vector<sb::Action> actions;
  for (int k = 0; k < 6; ++k) actions.push_back({0.02, 0, 0, 0, 0, 0, 1});       // start
  for (int k = 0; k < 4; ++k) actions.push_back({0, 0.03, -0.01, 0, 0, 0.1, 1});  // a turn, faster
  for (int k = 0; k < 3; ++k) actions.push_back({-0.02, 0, 0.01, 0, 0.05, 0, 1}); // reversal
  for (int k = 0; k < 4; ++k) actions.push_back({0, 0, 0, 0, 0, 0, 1});          // stop
  auto worst = [&](bool feedforward) {
    sb::CartesianControllerConfig config;
    config.velocity_feedforward = feedforward;
    HomeRig rig(config);
    double worst_m = 0, worst_rad = 0;
    for (const sb::Action& a : actions) {
      const Eigen::Isometry3d before = rig.tcp();
      const sb::StepResult r = rig.ctrl->step(a);
      EXPECT_FALSE(r.target_reanchored || r.speed_limited || r.clamped);
      const Eigen::Isometry3d expected = sb::compose_action(before, a), after = rig.tcp();
      worst_m = std::max(worst_m, (expected.translation() - after.translation()).norm());
      worst_rad = std::max(worst_rad, rotation_angle(expected.linear(), after.linear()));
    }
    std::printf("velocity feed-forward %s: worst step error %.3f mm, %.5f rad\n", feedforward ? "on" : "off",
                1e3 * worst_m, worst_rad);
    return std::make_pair(worst_m, worst_rad);
  };
  const auto with = worst(true), without = worst(false);
  EXPECT_LT(with.first, 1e-3);
  EXPECT_LT(with.second, 5e-3);
  EXPECT_GT(without.first, 2 * with.first);  // the feed-forward is what makes the difference
}

// preview() says what step() will do, without doing it: same clamping, IK residual, speed limit,
// re-anchoring and commanded pose; mjData and the controller's state untouched.
TEST(CartesianController, PreviewPredictsTheStepWithoutTakingIt) {
  HomeRig rig;
  for (const sb::Action& a : {sb::Action{0.01, -0.02, 0.005, 0, 0, 0.1, 1}, sb::Action{0.2, 0, 0, 0, 0, 0, 1},
                              sb::Action{0, 0, 0, 0.24, 0.24, 0.24, 0}}) {
    const std::vector<mjtNum> qpos_before(rig.ur3.data()->qpos, rig.ur3.data()->qpos + rig.ur3.model()->nq);
    const double time_before = rig.ur3.data()->time;
    const Eigen::Isometry3d target_before = rig.ctrl->T_world_tcpTarget();
    const sb::StepResult predicted = rig.ctrl->preview(a);
    EXPECT_EQ(rig.ur3.data()->time, time_before);
    EXPECT_TRUE(std::equal(qpos_before.begin(), qpos_before.end(), rig.ur3.data()->qpos));
    EXPECT_TRUE(rig.ctrl->T_world_tcpTarget().isApprox(target_before, 0.0));
    const sb::StepResult taken = rig.ctrl->step(a);
    EXPECT_EQ(predicted.clamped, taken.clamped);
    EXPECT_EQ(predicted.speed_limited, taken.speed_limited);
    EXPECT_EQ(predicted.target_reanchored, taken.target_reanchored);
    EXPECT_EQ(predicted.ik_position_error_m, taken.ik_position_error_m);
    EXPECT_TRUE(predicted.T_world_tcpCommand.isApprox(taken.T_world_tcpCommand, 0.0));
    EXPECT_TRUE(rig.ctrl->T_world_tcpCommand().isApprox(taken.T_world_tcpCommand, 0.0));
  }
  EXPECT_THROW(rig.ctrl->preview(sb::Action{std::nan(""), 0, 0, 0, 0, 0, 1}), std::invalid_argument);
}
