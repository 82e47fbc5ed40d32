// Tests of the UR3 MJCF against the published DH kinematics and of its actuators and gripper.
#include "spacevla/sim_backend/ur3_model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

namespace sb = spacevla::sim_backend;

namespace {

const std::string kAssets = SPACEVLA_ASSETS_DIR;

double rotation_angle_between(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

std::string temp_path(const std::string& name) {
  return testing::TempDir() + "/" + name;
}

}  // namespace

TEST(Ur3Model, Loads) {
  sb::Ur3Model ur3;
  const mjModel* m = ur3.model();
  EXPECT_EQ(m->nq, 8);  // 6 arm hinges + 2 finger slides
  EXPECT_EQ(m->nu, 7);  // 6 arm servos + 1 gripper
  EXPECT_EQ(m->opt.integrator, mjINT_IMPLICIT);
  EXPECT_EQ(m->opt.cone, mjCONE_ELLIPTIC);
  EXPECT_NEAR(m->opt.impratio, 10.0, 1e-12);
  EXPECT_EQ(m->opt.noslip_iterations, 5);
  EXPECT_LE(m->opt.timestep, 0.002);
  // Masses from docs/DESIGN.md section 8.
  const char* links[] = {"shoulder_link", "upper_arm_link", "forearm_link",
                         "wrist_1_link",  "wrist_2_link",   "wrist_3_link"};
  const double masses[] = {2.0, 3.42, 1.26, 0.8, 0.8, 0.35};
  for (int i = 0; i < 6; ++i) {
    const int b = mj_name2id(m, mjOBJ_BODY, links[i]);
    ASSERT_GE(b, 0) << links[i];
    EXPECT_NEAR(m->body_mass[b], masses[i], 1e-9) << links[i];
  }
  // Joint limits +-2 pi and torque limits from section 8.
  for (int i = 0; i < 6; ++i) {
    const int j = ur3.indices().arm_joint[i];
    EXPECT_TRUE(m->jnt_limited[j]);
    EXPECT_NEAR(m->jnt_range[2 * j], -sb::kUr3JointLimit, 1e-6);
    EXPECT_NEAR(m->jnt_range[2 * j + 1], sb::kUr3JointLimit, 1e-6);
    const int a = ur3.indices().arm_actuator[i];
    EXPECT_NEAR(m->actuator_forcerange[2 * a + 1], sb::kUr3MaxTorque[i], 1e-9);
    EXPECT_NEAR(m->actuator_forcerange[2 * a], -sb::kUr3MaxTorque[i], 1e-9);
  }
  // Pads are friction pads with torsional friction.
  for (int g : ur3.indices().pad_geom) EXPECT_GE(m->geom_condim[g], 4);
}

TEST(Ur3Model, DhFkMatchesHandDerivedPoses) {
  // Hand-derived positions, independent of the MJCF (the FK comparison below would not notice a
  // mistake made the same way in both). All joints at zero: the arm lies stretched along -x, and
  // in standard DH the flange sits at p = (a2 + a3, -(d4 + d6), d1 - d5).
  const Eigen::Isometry3d t = sb::ur3_dh_fk({0, 0, 0, 0, 0, 0});
  EXPECT_NEAR(t.translation().x(), -0.24365 - 0.21325, 1e-12);
  EXPECT_NEAR(t.translation().y(), -0.11235 - 0.0819, 1e-12);
  EXPECT_NEAR(t.translation().z(), 0.1519 - 0.08535, 1e-12);
  // Upright (q = [0, -pi/2, 0, -pi/2, 0, 0]): the arm points straight up, so the flange sits at
  // height d1 - a2 - a3 + d5 and is offset by -(d4 + d6) along y.
  const Eigen::Isometry3d up = sb::ur3_dh_fk({0, -sb::kPi / 2, 0, -sb::kPi / 2, 0, 0});
  EXPECT_NEAR(up.translation().x(), 0.0, 1e-12);
  EXPECT_NEAR(up.translation().y(), -0.19425, 1e-12);
  EXPECT_NEAR(up.translation().z(), 0.1519 + 0.24365 + 0.21325 + 0.08535, 1e-12);
}

TEST(Ur3Model, FlangeSiteMatchesDhFk) {
  sb::Ur3Model ur3;
  std::mt19937 rng(12345);
  std::uniform_real_distribution<double> u(-sb::kPi, sb::kPi);
  double worst_pos = 0, worst_rot = 0;
  for (int n = 0; n < 100; ++n) {
    sb::JointVector q;
    for (double& v : q) v = u(rng);
    ur3.set_arm_qpos(q);
    ur3.kinematics();
    const Eigen::Isometry3d dh = sb::ur3_dh_fk(q) * sb::kT_flangeDh_flangeSite();
    const Eigen::Isometry3d mj = ur3.flange_pose();
    const double dp = (dh.translation() - mj.translation()).norm();
    const double dr = rotation_angle_between(dh.linear(), mj.linear());
    worst_pos = std::max(worst_pos, dp);
    worst_rot = std::max(worst_rot, dr);
    EXPECT_LT(dp, 1e-3) << "config " << n;
    EXPECT_LT(dr, 1e-3) << "config " << n;
  }
  std::printf("flange vs DH over 100 configs: worst position %.3g m, worst rotation %.3g rad\n",
              worst_pos, worst_rot);
  // The tcp site is 0.08 m along the flange z axis with the flange's orientation.
  ur3.set_arm_qpos({0.3, -1.0, 1.2, -0.5, 0.7, 0.2});
  ur3.kinematics();
  const Eigen::Isometry3d f = ur3.flange_pose(), t = ur3.tcp_pose();
  EXPECT_LT((t.translation() - (f * Eigen::Vector3d(0, 0, 0.08))).norm(), 1e-9);
  EXPECT_LT(rotation_angle_between(f.linear(), t.linear()), 1e-9);
}

TEST(Ur3Model, PositionServosReachTargetUnderGravity) {
  const sb::JointVector targets[] = {
      {0.4, -1.0, 1.2, -1.7, -1.5708, 0.6},
      {-1.2, -2.2, -1.0, 0.8, 1.0, -2.0},
      sb::kUr3HomeQ,
  };
  for (const auto& target : targets) {
    sb::Ur3Model ur3;
    ASSERT_LT(ur3.model()->opt.gravity[2], -9.0);
    ur3.set_arm_ctrl(target);
    ur3.set_gripper_ctrl(0.5);
    const int steps = static_cast<int>(std::lround(2.0 / ur3.model()->opt.timestep));
    ur3.step(steps);
    const sb::JointVector q = ur3.arm_qpos();
    for (int i = 0; i < 6; ++i) {
      EXPECT_NEAR(q[i], target[i], 0.01) << "joint " << i;
      EXPECT_LT(std::abs(ur3.data()->qvel[ur3.indices().arm_dof[i]]), 0.05) << "joint " << i;
    }
  }
}

TEST(Ur3Model, GripperCtrlSetsPadWidth) {
  sb::Ur3Model ur3;
  ur3.set_arm_qpos(sb::kUr3HomeQ);
  ur3.set_arm_ctrl(sb::kUr3HomeQ);
  ur3.forward();
  const int steps = static_cast<int>(std::lround(1.0 / ur3.model()->opt.timestep));

  ur3.set_gripper_ctrl(1.0);
  ur3.step(steps);
  const double open = ur3.pad_gap();
  EXPECT_NEAR(open, sb::kGripperMaxWidth, 1e-3);
  EXPECT_NEAR(open, sb::gripper_width_from_ctrl(1.0), 1e-3);
  // The fingers move symmetrically about the tcp.
  const auto& idx = ur3.indices();
  EXPECT_NEAR(ur3.data()->qpos[idx.finger_qpos[0]], ur3.data()->qpos[idx.finger_qpos[1]], 1e-3);

  ur3.set_gripper_ctrl(0.0);
  ur3.step(steps);
  const double closed = ur3.pad_gap();
  EXPECT_NEAR(closed, 0.0, 1e-3);

  ur3.set_gripper_ctrl(0.5);
  ur3.step(steps);
  EXPECT_NEAR(ur3.pad_gap(), sb::gripper_width_from_ctrl(0.5), 1e-3);
  EXPECT_NEAR(sb::gripper_ctrl_from_width(sb::gripper_width_from_ctrl(0.3)), 0.3, 1e-12);
}

// A 4 cm, 0.2 kg cube held only by friction between the pads stays in the hand while the arm moves.
TEST(Ur3Model, FrictionGraspHoldsACubeWhileTheArmMoves) {
  const std::string path = temp_path("ur3_grasp_scene.xml");
  {
    std::ofstream f(path);
    // MuJoCo 2.2.2 prefixes every <include> path, even an absolute one, with the main file's folder.
    const std::string robot =
        std::filesystem::relative(kAssets + "/robots/ur3_robot.xml", testing::TempDir()).string();
    f << "<mujoco><option timestep=\"0.002\" integrator=\"implicit\" cone=\"elliptic\" "
         "impratio=\"10\" noslip_iterations=\"5\"/><include file=\"" << robot << "\"/><worldbody>"
         "<body name=\"cube\" pos=\"1 1 1\"><freejoint name=\"cube_free\"/>"
         "<geom name=\"cube_geom\" type=\"box\" size=\"0.02 0.02 0.02\" mass=\"0.2\" condim=\"4\"/>"
         "</body></worldbody></mujoco>\n";
  }
  sb::Ur3Model ur3(path);
  const mjModel* m = ur3.model();
  mjData* d = ur3.data();
  const auto& idx = ur3.indices();
  ur3.set_arm_qpos(sb::kUr3HomeQ);
  ur3.set_arm_ctrl(sb::kUr3HomeQ);
  d->qpos[idx.finger_qpos[0]] = d->qpos[idx.finger_qpos[1]] = 0.0195;  // pads just touching
  ur3.kinematics();
  const Eigen::Isometry3d tcp0 = ur3.tcp_pose();
  const int adr = m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, "cube_free")];
  const Eigen::Quaterniond q0(tcp0.linear());
  for (int k = 0; k < 3; ++k) d->qpos[adr + k] = tcp0.translation()[k];
  d->qpos[adr + 3] = q0.w(), d->qpos[adr + 4] = q0.x(), d->qpos[adr + 5] = q0.y(), d->qpos[adr + 6] = q0.z();
  ur3.set_gripper_ctrl(0.0);
  ur3.forward();
  const int cube = mj_name2id(m, mjOBJ_BODY, "cube");
  auto cube_in_tcp = [&] {
    const Eigen::Vector3d p(d->xpos[3 * cube], d->xpos[3 * cube + 1], d->xpos[3 * cube + 2]);
    return Eigen::Vector3d(ur3.tcp_pose().inverse() * p);
  };
  ur3.step(250);  // squeeze for 0.5 s
  const Eigen::Vector3d held = cube_in_tcp();
  EXPECT_LT(held.norm(), 0.01);
  // Swing the arm (shoulder pan +1 rad, lift +0.5 rad, wrist 2 +1 rad) along a 1 s linear ramp of
  // servo targets, as a controller would, then hold for 0.5 s.
  sb::JointVector target = sb::kUr3HomeQ;
  target[0] += 1.0;
  target[1] += 0.5;
  target[4] += 1.0;
  const int ramp_steps = 500;
  for (int s = 1; s <= ramp_steps + 250; ++s) {
    const double a = std::min(1.0, static_cast<double>(s) / ramp_steps);
    sb::JointVector c;
    for (int i = 0; i < 6; ++i) c[i] = sb::kUr3HomeQ[i] + a * (target[i] - sb::kUr3HomeQ[i]);
    ur3.set_arm_ctrl(c);
    ur3.step();
  }
  EXPECT_LT(std::abs(ur3.arm_qpos()[0] - target[0]), 0.01);
  const Eigen::Vector3d after = cube_in_tcp();
  EXPECT_LT((after - held).norm(), 0.003) << "cube slipped by " << (after - held).norm() << " m";
  EXPECT_NEAR(ur3.pad_gap(), 0.04, 2e-3);  // the cube keeps the pads apart
  std::remove(path.c_str());
}

TEST(Ur3Model, MissingFileErrorNamesTheFile) {
  const std::string path = temp_path("no_such_dir/ur3_missing.xml");
  try {
    sb::load_mjcf(path);
    FAIL() << "expected MjcfLoadError";
  } catch (const sb::MjcfLoadError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
}

TEST(Ur3Model, BrokenFileErrorNamesTheFileAndMuJoCosReason) {
  const std::string path = temp_path("ur3_broken.xml");
  {
    std::ofstream f(path);
    f << "<mujoco model=\"broken\"><worldbody><body name=\"b\"><geom type=\"sphere\" size=\"0.1\"/>"
         "</worldbody></mujoco>\n";  // <body> never closed
  }
  try {
    sb::Ur3Model bad(path);
    FAIL() << "expected MjcfLoadError";
  } catch (const sb::MjcfLoadError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(path), std::string::npos) << what;
    EXPECT_GT(what.size(), path.size() + 30) << "no MuJoCo error text in: " << what;
  }
  std::remove(path.c_str());
}

TEST(Ur3Model, ModelWithoutUr3PartsIsRejectedByName) {
  const std::string path = temp_path("not_a_ur3.xml");
  {
    std::ofstream f(path);
    f << "<mujoco><worldbody><geom type=\"plane\" size=\"1 1 0.1\"/></worldbody></mujoco>\n";
  }
  try {
    sb::Ur3Model bad(path);
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("shoulder_pan_joint"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}
