// Tabletop scene (sim_backend/scene): every object loads, settles upright on the table when dropped,
// its grasp sites sit at the objects.json points, the open gripper clears the table at home, the
// collision geoms match the visual mesh, bad specs fail with clear messages, every affordance is
// kinematically reachable from kReachRegion, and every affordance holds a friction grasp (no welds).
#include "spacevla/sim_backend/tabletop.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "spacevla/projection/asset_catalog.hpp"

namespace sb = spacevla::sim_backend;
using Eigen::Matrix3d;
using Eigen::Vector3d;

namespace {

Matrix3d geom_rot_world(const mjData* d, int g) {
  Matrix3d R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R(r, c) = d->geom_xmat[9 * g + 3 * r + c];
  return R;
}

// Lowest world z of a collision primitive.
double lowest_z(const mjModel* m, const mjData* d, int g) {
  const Matrix3d R = geom_rot_world(d, g);
  const double zc = d->geom_xpos[3 * g + 2];
  const mjtNum* s = m->geom_size + 3 * g;
  switch (m->geom_type[g]) {
    case mjGEOM_BOX:
      return zc - std::abs(R(2, 0)) * s[0] - std::abs(R(2, 1)) * s[1] - std::abs(R(2, 2)) * s[2];
    case mjGEOM_CAPSULE:
      return zc - std::abs(R(2, 2)) * s[1] - s[0];
    case mjGEOM_SPHERE:
      return zc - s[0];
    case mjGEOM_CYLINDER:
      return zc - std::abs(R(2, 2)) * s[1] - s[0] * std::sqrt(std::max(0.0, 1 - R(2, 2) * R(2, 2)));
    default:
      ADD_FAILURE() << "unexpected collision geom type " << m->geom_type[g];
      return 0;
  }
}

// Axis-aligned box of a body's primitive geom in its body frame (from the compiled model).
void extend_body_aabb(const mjModel* m, int g, Vector3d& lo, Vector3d& hi) {
  const Vector3d p(m->geom_pos[3 * g], m->geom_pos[3 * g + 1], m->geom_pos[3 * g + 2]);
  const Eigen::Quaterniond q(m->geom_quat[4 * g], m->geom_quat[4 * g + 1], m->geom_quat[4 * g + 2],
                             m->geom_quat[4 * g + 3]);
  const Matrix3d R = q.toRotationMatrix();
  const mjtNum* s = m->geom_size + 3 * g;
  Vector3d half;
  if (m->geom_type[g] == mjGEOM_BOX) {
    half = R.cwiseAbs() * Vector3d(s[0], s[1], s[2]);
  } else if (m->geom_type[g] == mjGEOM_CAPSULE) {
    half = R.col(2).cwiseAbs() * s[1] + Vector3d::Constant(s[0]);
  } else if (m->geom_type[g] == mjGEOM_SPHERE) {
    half = Vector3d::Constant(s[0]);
  } else {
    ADD_FAILURE() << "unexpected collision geom type " << m->geom_type[g];
    return;
  }
  lo = lo.cwiseMin(p - half);
  hi = hi.cwiseMax(p + half);
}

sb::TabletopSpec spec_for(const std::string& object) {
  sb::TabletopSpec s;
  s.object = object;
  s.x = 0.31;
  s.y = 0.07;
  s.yaw = 0.7;
  return s;
}

bool is_robot_geom(const mjModel* m, int g, int table_body, int object_body) {
  const int b = m->geom_bodyid[g];
  return b != 0 && b != table_body && b != object_body;
}

}  // namespace

TEST(Tabletop, EveryObjectLoads) {
  for (const char* name : sb::kTabletopObjects) {
    SCOPED_TRACE(name);
    sb::MjModelPtr m = sb::load_tabletop(spec_for(name));
    ASSERT_NE(m, nullptr);
    const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
    EXPECT_GE(idx.object_collision_geoms.size(), 8u);
    EXPECT_EQ(m->geom_contype[idx.object_visual_geom], 0);
    EXPECT_EQ(m->geom_conaffinity[idx.object_visual_geom], 0);
    EXPECT_EQ(m->geom_group[idx.object_visual_geom], 1);
    EXPECT_EQ(m->geom_type[idx.object_visual_geom], mjGEOM_MESH);
    for (int g : idx.object_collision_geoms) {
      EXPECT_TRUE(m->geom_type[g] == mjGEOM_BOX || m->geom_type[g] == mjGEOM_CAPSULE || m->geom_type[g] == mjGEOM_SPHERE)
          << g;
      EXPECT_EQ(m->geom_contype[g], 1);
      EXPECT_EQ(m->geom_conaffinity[g], 1);
    }
    EXPECT_NEAR(m->body_mass[idx.object_body], sb::object_mass(name), 1e-9);
    EXPECT_EQ(m->jnt_type[idx.object_joint], mjJNT_FREE);
    EXPECT_EQ(idx.grasp_sites.size(), 2u);
    // Options copied from assets/robots/ur3.xml.
    EXPECT_DOUBLE_EQ(m->opt.timestep, 0.002);
    EXPECT_EQ(m->opt.integrator, mjINT_IMPLICIT);
    EXPECT_EQ(m->opt.cone, mjCONE_ELLIPTIC);
    EXPECT_DOUBLE_EQ(m->opt.impratio, 10);
    EXPECT_EQ(m->opt.noslip_iterations, 5);
    EXPECT_GE(m->nlight, 1);
  }
}

TEST(Tabletop, DroppedObjectsSettleUprightOnTheTable) {
  for (const char* name : sb::kTabletopObjects) {
    SCOPED_TRACE(name);
    sb::TabletopSpec spec = spec_for(name);
    spec.drop_height = 0.01;
    sb::MjModelPtr m = sb::load_tabletop(spec);
    sb::MjDataPtr d(mj_makeData(m.get()));
    const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
    sb::reset_to_home(m.get(), d.get());
    const Vector3d p0(d->xpos[3 * idx.object_body], d->xpos[3 * idx.object_body + 1], 0);
    const int steps = static_cast<int>(std::lround(1.5 / m->opt.timestep));
    for (int i = 0; i < steps; ++i) mj_step(m.get(), d.get());

    const mjtNum* xm = d->xmat + 9 * idx.object_body;
    const double tilt = std::acos(std::min(1.0, xm[8]));
    EXPECT_LT(tilt, 5.0 * sb::kPi / 180.0) << "tilt " << tilt;
    const Vector3d p1(d->xpos[3 * idx.object_body], d->xpos[3 * idx.object_body + 1], 0);
    EXPECT_LT((p1 - p0).norm(), 0.01);
    double low = 1e9;
    for (int g : idx.object_collision_geoms) low = std::min(low, lowest_z(m.get(), d.get(), g));
    EXPECT_NEAR(low, sb::kTableTopZ, 0.003);
    // ... and the object frame (the visual mesh's bottom) rests on the table top, too.
    EXPECT_NEAR(d->xpos[3 * idx.object_body + 2], sb::kTableTopZ, 0.003);
    const mjtNum* v = d->qvel + idx.object_dof;
    EXPECT_LT(Vector3d(v[0], v[1], v[2]).norm(), 0.01);  // at rest
    EXPECT_LT(Vector3d(v[3], v[4], v[5]).norm(), 0.1);
    // The yaw stayed put too.
    const double yaw = std::atan2(xm[3], xm[0]);
    EXPECT_NEAR(std::remainder(yaw - spec.yaw, 2 * sb::kPi), 0.0, 0.05);
  }
}

TEST(Tabletop, GraspSitesMatchObjectsJson) {
  const spacevla::projection::AssetCatalog catalog(SPACEVLA_ASSETS_DIR);
  for (const char* name : sb::kTabletopObjects) {
    SCOPED_TRACE(name);
    sb::TabletopSpec spec = spec_for(name);
    spec.x = 0.27;
    spec.y = -0.11;
    spec.yaw = -2.3;
    sb::MjModelPtr m = sb::load_tabletop(spec);
    sb::MjDataPtr d(mj_makeData(m.get()));
    const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
    mj_forward(m.get(), d.get());
    const Eigen::Isometry3d T = sb::object_pose(spec);
    const auto& asset = catalog.object(name);
    ASSERT_EQ(idx.grasp_sites.size(), asset.grasps.size());
    for (const auto& g : asset.grasps) {
      SCOPED_TRACE(g.name);
      ASSERT_EQ(idx.grasp_sites.count(g.name), 1u);
      const int s = idx.grasp_sites.at(g.name);
      EXPECT_EQ(mj_name2id(m.get(), mjOBJ_SITE, sb::grasp_site_name(g.name).c_str()), s);
      const Eigen::Isometry3d Ts = sb::site_pose(d.get(), s);
      EXPECT_LT((Ts.translation() - T * g.p_object).norm(), 1e-6);
      EXPECT_LT((Ts.linear().col(2) - T.linear() * g.approach_object).norm(), 1e-6);  // z = approach
    }
    const Eigen::Isometry3d Tc = sb::site_pose(d.get(), idx.object_center_site);
    const double h = asset.bbox_max.z() - asset.bbox_min.z();
    EXPECT_LT((Tc.translation() - T * Vector3d(0, 0, h / 2)).norm(), 1e-6);
  }
}

class HomePose : public ::testing::TestWithParam<int> {};

TEST_P(HomePose, OpenGripperClearsTheTable) {
  const sb::JointVector q = GetParam() == 0 ? sb::kUr3HomeQ : sb::kTabletopReadyQ;
  sb::MjModelPtr m = sb::load_tabletop(spec_for("mug"));
  sb::MjDataPtr d(mj_makeData(m.get()));
  const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
  sb::reset_to_home(m.get(), d.get(), q);
  EXPECT_NEAR(d->ten_length[m->actuator_trnid[2 * idx.robot.gripper_actuator]], sb::kGripperMaxWidth, 1e-9);
  auto robot_table_contacts = [&] {
    int n = 0;
    for (int i = 0; i < d->ncon; ++i) {
      const int g1 = d->contact[i].geom1, g2 = d->contact[i].geom2;
      const bool t1 = m->geom_bodyid[g1] == idx.table_body, t2 = m->geom_bodyid[g2] == idx.table_body;
      if ((t1 && is_robot_geom(m.get(), g2, idx.table_body, idx.object_body)) ||
          (t2 && is_robot_geom(m.get(), g1, idx.table_body, idx.object_body))) {
        ADD_FAILURE() << "robot geom touches the table: " << mj_id2name(m.get(), mjOBJ_GEOM, g1) << " / "
                      << mj_id2name(m.get(), mjOBJ_GEOM, g2) << " dist " << d->contact[i].dist;
        ++n;
      }
    }
    return n;
  };
  EXPECT_EQ(robot_table_contacts(), 0);
  // The gripper hangs well above the table top, open.
  const Eigen::Isometry3d tcp = sb::site_pose(d.get(), idx.robot.tcp_site);
  EXPECT_GT(tcp.translation().z(), sb::kTableTopZ + 0.05);
  for (int g = 0; g < m->ngeom; ++g) {
    const int b = m->geom_bodyid[g];
    const char* bn = mj_id2name(m.get(), mjOBJ_BODY, b);
    const std::string body = bn ? bn : "";
    if (body == "gripper_base" || body == "finger_left" || body == "finger_right") {
      EXPECT_GT(lowest_z(m.get(), d.get(), g), sb::kTableTopZ + 0.02) << mj_id2name(m.get(), mjOBJ_GEOM, g);
    }
  }
  // Holding home for 0.5 s keeps it that way (the servos hold the arm up).
  for (int i = 0; i < 250; ++i) mj_step(m.get(), d.get());
  EXPECT_EQ(robot_table_contacts(), 0);
  EXPECT_NEAR(sb::site_pose(d.get(), idx.robot.tcp_site).translation().z(), tcp.translation().z(), 0.01);
  if (GetParam() == 1) {  // the ready pose hovers over the reach region, tool down
    EXPECT_TRUE(sb::kReachRegion.contains(tcp.translation().x(), tcp.translation().y()));
    EXPECT_LT((tcp.linear().col(2) + Vector3d::UnitZ()).norm(), 1e-6);
  } else {  // kUr3HomeQ: over -x, behind the table's back edge
    EXPECT_LT(tcp.translation().x(), sb::kTableFramePos[0] - sb::kTableHalfExtent[0]);
  }
}
INSTANTIATE_TEST_SUITE_P(Tabletop, HomePose, ::testing::Values(0, 1),
                         [](const auto& info) { return info.param == 0 ? "Ur3Home" : "TabletopReady"; });

namespace {
// Damped-least-squares IK on the DH kinematics for the tcp (0.08 m along the flange z axis):
// position and tool z axis, and, when y_target is non-zero, the tool y axis (the closing direction)
// too. True when it gets within 0.1 mm and 0.06 deg; q_out gets the solution.
Eigen::Matrix<double, 9, 1> ik_residual(const sb::JointVector& q, const Vector3d& p_target,
                                        const Vector3d& z_target, const Vector3d& y_target) {
  const Eigen::Isometry3d T = sb::ur3_dh_fk(q);
  const Vector3d z = T.linear().col(2), p = T.translation() + 0.08 * z;
  Eigen::Matrix<double, 9, 1> r;
  r << p - p_target, 0.3 * (z - z_target), Vector3d::Zero();
  if (y_target.squaredNorm() > 0) r.tail<3>() = 0.3 * (T.linear().col(1) - y_target);
  return r;
}
bool ik_solve(const Vector3d& p_target, const Vector3d& z_target, const Vector3d& y_target,
              sb::JointVector* q_out, const sb::JointVector* q_seed = nullptr) {
  unsigned state = 12345;
  auto rnd = [&] {
    state = state * 1664525u + 1013904223u;
    return (state >> 8) / 16777216.0 * 2 * sb::kPi - sb::kPi;
  };
  double best_low = -1e9;
  for (int seed = 0; seed < 40; ++seed) {
    sb::JointVector q = sb::kTabletopReadyQ;
    if (seed == 0 && q_seed) {
      q = *q_seed;
    } else if (seed <= 1) {
      q[0] = std::atan2(p_target.y(), p_target.x()) + sb::kPi;
    } else {
      q = {rnd(), rnd(), rnd(), rnd(), rnd(), rnd()};
    }
    for (int it = 0; it < 300; ++it) {
      const auto r = ik_residual(q, p_target, z_target, y_target);
      if (r.norm() < 1e-7) break;
      Eigen::Matrix<double, 9, 6> J;
      for (int j = 0; j < 6; ++j) {
        sb::JointVector qq = q;
        qq[j] += 1e-6;
        J.col(j) = (ik_residual(qq, p_target, z_target, y_target) - r) / 1e-6;
      }
      Eigen::Matrix<double, 6, 1> dq =
          -(J.transpose() * J + 1e-4 * Eigen::Matrix<double, 6, 6>::Identity()).ldlt().solve(J.transpose() * r);
      if (dq.norm() > 0.3) dq *= 0.3 / dq.norm();
      for (int j = 0; j < 6; ++j) q[j] += dq[j];
    }
    const Eigen::Isometry3d T = sb::ur3_dh_fk(q);
    const Vector3d z = T.linear().col(2), p = T.translation() + 0.08 * z;
    const bool y_ok = y_target.squaredNorm() == 0 || T.linear().col(1).dot(y_target) > std::cos(1e-3);
    if ((p - p_target).norm() < 1e-4 && z.dot(z_target) > std::cos(1e-3) && y_ok) {
      if (!q_out) return true;
      // Wrap each joint next to the seed (or into [-pi, pi]) so servo moves take the short way.
      for (int j = 0; j < 6; ++j) {
        const double ref = q_seed ? (*q_seed)[j] : 0.0;
        q[j] = ref + std::remainder(q[j] - ref, 2 * sb::kPi);
      }
      if (seed == 0 && q_seed) {  // continuity with the seed wins
        *q_out = q;
        return true;
      }
      // Otherwise keep the solution whose lowest joint (DH frames 1..5) is highest: elbow up,
      // wrist clear of the table.
      Eigen::Isometry3d F = Eigen::Isometry3d::Identity();
      double low = 1e9;
      for (int i = 0; i < 5; ++i) {
        F = F * sb::ur3_dh_link(i, q[i]);
        low = std::min(low, F.translation().z());
      }
      if (low > best_low) {
        best_low = low;
        *q_out = q;
      }
    }
  }
  return best_low > -1e8;
}
bool ik_reachable(const Vector3d& p_target, const Vector3d& z_target) {
  return ik_solve(p_target, z_target, Vector3d::Zero(), nullptr);
}
}  // namespace

TEST(Tabletop, ReachRegionReachesEveryAffordance) {
  // At the corners, edge midpoints and centre of kReachRegion, the tcp reaches every grasp point
  // coming along -approach, with the object turned by reachable_yaw (both sides); the top-down
  // affordances near the axis (approach z > 0.9, within 0.1 m of it: rims, cap) at 8 yaws as well.
  const spacevla::projection::AssetCatalog catalog(SPACEVLA_ASSETS_DIR);
  const auto& R = sb::kReachRegion;
  int checked = 0;
  for (const char* name : sb::kTabletopObjects) {
    for (const auto& g : catalog.object(name).grasps) {
      for (double x : {R.x_min, (R.x_min + R.x_max) / 2, R.x_max}) {
        for (double y : {R.y_min, (R.y_min + R.y_max) / 2, R.y_max}) {
          sb::TabletopSpec s;
          s.object = name;
          s.x = x;
          s.y = y;
          std::vector<double> yaws = {sb::reachable_yaw(s, g.name, x, y, +1), sb::reachable_yaw(s, g.name, x, y, -1)};
          if (g.approach_object.z() > 0.9 && g.p_object.head<2>().norm() < 0.1)
            for (int k = 0; k < 8; ++k) yaws.push_back(k * sb::kPi / 4);
          for (double yaw : yaws) {
            s.yaw = yaw;
            const Eigen::Isometry3d T = sb::object_pose(s);
            EXPECT_TRUE(ik_reachable(T * g.p_object, -(T.linear() * g.approach_object)))
                << name << " " << g.name << " at (" << x << ", " << y << ") yaw " << yaw;
            ++checked;
          }
        }
      }
    }
  }
  EXPECT_EQ(checked, 8 * 9 * 2 + 3 * 9 * 8);
  // ... and it is not vacuous: the mug handle facing straight away from the robot at the far edge
  // is out of reach.
  sb::TabletopSpec s;
  s.object = "mug";
  s.x = R.x_max;
  s.y = 0;
  s.yaw = 0;
  const Eigen::Isometry3d T = sb::object_pose(s);
  const auto& h = catalog.object("mug").grasp("handle");
  EXPECT_FALSE(ik_reachable(T * h.p_object, -(T.linear() * h.approach_object)));
}

TEST(Tabletop, CollisionGeomsMatchTheVisualMesh) {
  for (const char* name : sb::kTabletopObjects) {
    SCOPED_TRACE(name);
    sb::MjModelPtr m = sb::load_tabletop(spec_for(name));
    const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
    // Bounding box of the visual mesh as compiled, in the body frame.
    const int g = idx.object_visual_geom, mesh = m->geom_dataid[g];
    const Vector3d gp(m->geom_pos[3 * g], m->geom_pos[3 * g + 1], m->geom_pos[3 * g + 2]);
    const Eigen::Quaterniond gq(m->geom_quat[4 * g], m->geom_quat[4 * g + 1], m->geom_quat[4 * g + 2],
                                m->geom_quat[4 * g + 3]);
    Vector3d mlo = Vector3d::Constant(1e9), mhi = Vector3d::Constant(-1e9);
    for (int v = 0; v < m->mesh_vertnum[mesh]; ++v) {
      const float* p = m->mesh_vert + 3 * (m->mesh_vertadr[mesh] + v);
      const Vector3d w = gp + gq * Vector3d(p[0], p[1], p[2]);
      mlo = mlo.cwiseMin(w);
      mhi = mhi.cwiseMax(w);
    }
    // ... which is the objects.json box (sanity of the comparison itself).
    const spacevla::projection::AssetCatalog catalog(SPACEVLA_ASSETS_DIR);
    EXPECT_LT((mlo - catalog.object(name).bbox_min).norm(), 1e-5);
    EXPECT_LT((mhi - catalog.object(name).bbox_max).norm(), 1e-5);
    Vector3d clo = Vector3d::Constant(1e9), chi = Vector3d::Constant(-1e9);
    for (int c : idx.object_collision_geoms) extend_body_aabb(m.get(), c, clo, chi);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(clo[k], mlo[k], 0.005) << "min axis " << k;
      EXPECT_NEAR(chi[k], mhi[k], 0.005) << "max axis " << k;
    }
  }
}

TEST(Tabletop, CollisionGeomsCoverTheGraspPoints) {
  // Each grasp point lies on (within 2 mm of) the surface of some collision geom: the gripper meets
  // the collision model where the marker is drawn.
  const spacevla::projection::AssetCatalog catalog(SPACEVLA_ASSETS_DIR);
  for (const char* name : sb::kTabletopObjects) {
    SCOPED_TRACE(name);
    sb::MjModelPtr m = sb::load_tabletop(spec_for(name));
    sb::MjDataPtr d(mj_makeData(m.get()));
    const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
    mj_forward(m.get(), d.get());
    for (const auto& [aff, s] : idx.grasp_sites) {
      SCOPED_TRACE(aff);
      const Vector3d p(d->site_xpos[3 * s], d->site_xpos[3 * s + 1], d->site_xpos[3 * s + 2]);
      double best = 1e9;  // signed distance to the union (negative inside)
      for (int g : idx.object_collision_geoms) {
        const Matrix3d R = geom_rot_world(d.get(), g);
        const Vector3d c(d->geom_xpos[3 * g], d->geom_xpos[3 * g + 1], d->geom_xpos[3 * g + 2]);
        const Vector3d q = R.transpose() * (p - c);
        const mjtNum* sz = m->geom_size + 3 * g;
        double sd;
        if (m->geom_type[g] == mjGEOM_BOX) {
          const Vector3d e = q.cwiseAbs() - Vector3d(sz[0], sz[1], sz[2]);
          sd = e.cwiseMax(0.0).norm() + std::min(0.0, e.maxCoeff());
        } else {
          const double z = std::clamp(q.z(), -sz[1], sz[1]);
          sd = (q - Vector3d(0, 0, z)).norm() - sz[0];
        }
        best = std::min(best, sd);
      }
      EXPECT_NEAR(best, 0.0, 0.002);
    }
  }
}

TEST(Tabletop, BadSpecsFailClearly) {
  sb::TabletopSpec s;
  s.object = "teapot";
  try {
    sb::tabletop_mjcf(s);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("unknown tabletop object 'teapot'"), std::string::npos) << what;
    EXPECT_NE(what.find("mug, pot, thermos, saucepan"), std::string::npos) << what;
  }
  EXPECT_THROW(sb::load_tabletop(s), std::invalid_argument);
  EXPECT_THROW(sb::object_mass("teapot"), std::invalid_argument);

  s.object = "saucepan";
  s.x = 0.95;  // the handle hangs off the far edge
  EXPECT_THROW(sb::tabletop_mjcf(s), std::invalid_argument);
  s.x = 0.3;
  s.drop_height = -0.01;
  EXPECT_THROW(sb::tabletop_mjcf(s), std::invalid_argument);
  s.drop_height = 0;
  s.yaw = std::nan("");
  EXPECT_THROW(sb::tabletop_mjcf(s), std::invalid_argument);

  sb::TabletopSpec bad_dir;
  bad_dir.assets_dir = "/nonexistent/assets";
  EXPECT_THROW(sb::load_tabletop(bad_dir), std::runtime_error);
}

TEST(Tabletop, MjcfIncludesTheRobotAndIsDeterministic) {
  const std::string a = sb::tabletop_mjcf(spec_for("pot")), b = sb::tabletop_mjcf(spec_for("pot"));
  EXPECT_EQ(a, b);
  EXPECT_NE(a.find("<include file=\"../robots/ur3_robot.xml\"/>"), std::string::npos);
  EXPECT_NE(a.find("file=\"../meshes/pot.obj\""), std::string::npos);
  sb::MjModelPtr m = sb::load_tabletop(spec_for("pot"));
  EXPECT_GE(mj_name2id(m.get(), mjOBJ_CAMERA, sb::kFrontCamera), 0);
  EXPECT_GE(mj_name2id(m.get(), mjOBJ_GEOM, "floor"), 0);
  EXPECT_NO_THROW(sb::Ur3Indices::find(m.get()));
}

// A friction grasp holds with these collision geoms: the gripper comes along -approach to the grasp
// point, the pads closing along the object's closing axis, and lifts the object 10 cm with the
// position servos. No welds.
struct GraspCase {
  const char* object;
  const char* affordance;
  double depth;       // tcp this far beyond the grasp point along -approach (pads' centre)
  int closing_axis;   // object-frame axis the pads close along (0 = x, 1 = y)
};

class FrictionGrasp : public ::testing::TestWithParam<GraspCase> {};

TEST_P(FrictionGrasp, LiftsTheObject) {
  const std::string name = GetParam().object, affordance = GetParam().affordance;
  sb::TabletopSpec spec;
  spec.object = name;
  spec.x = 0.30;
  spec.y = -0.05;
  spec.yaw = sb::reachable_yaw(spec, affordance, spec.x, spec.y);
  sb::MjModelPtr m = sb::load_tabletop(spec);
  sb::MjDataPtr d(mj_makeData(m.get()));
  const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
  const spacevla::projection::AssetCatalog catalog(SPACEVLA_ASSETS_DIR);
  const auto& g = catalog.object(name).grasp(affordance);
  const Eigen::Isometry3d T = sb::object_pose(spec);
  const Vector3d z_tool = -(T.linear() * g.approach_object), y_tool = T.linear().col(GetParam().closing_axis);
  const Vector3d p_grasp = T * g.p_object + GetParam().depth * z_tool;
  sb::JointVector q_pre, q_grasp, q_lift;
  // Pre-grasp 6 cm back along the approach; the lift goes straight up.
  ASSERT_TRUE(ik_solve(p_grasp - 0.06 * z_tool, z_tool, y_tool, &q_pre));
  ASSERT_TRUE(ik_solve(p_grasp, z_tool, y_tool, &q_grasp, &q_pre));
  ASSERT_TRUE(ik_solve(p_grasp + Vector3d(0, 0, 0.10), z_tool, y_tool, &q_lift, &q_grasp));

  sb::reset_to_home(m.get(), d.get(), q_pre);
  auto move = [&](const sb::JointVector& a, const sb::JointVector& b, double seconds, double gripper) {
    const int n = static_cast<int>(seconds / m->opt.timestep);
    for (int i = 0; i < n; ++i) {
      const double s = std::min(1.0, (i + 1.0) / (0.8 * n));
      for (int j = 0; j < 6; ++j) d->ctrl[idx.robot.arm_actuator[j]] = a[j] + s * (b[j] - a[j]);
      d->ctrl[idx.robot.gripper_actuator] = gripper;
      mj_step(m.get(), d.get());
    }
  };
  const double z0 = d->xpos[3 * idx.object_body + 2];
  move(q_pre, q_pre, 0.2, 1.0);
  move(q_pre, q_grasp, 0.6, 1.0);
  const Vector3d tcp_at_grasp = sb::site_pose(d.get(), idx.robot.tcp_site).translation();
  EXPECT_LT((tcp_at_grasp - p_grasp).norm(), 0.005) << "servos did not reach the grasp pose";
  EXPECT_NEAR(d->xpos[3 * idx.object_body + 2], z0, 0.002) << "the open gripper knocked the object";
  move(q_grasp, q_grasp, 0.5, 0.0);  // close
  move(q_grasp, q_lift, 1.0, 0.0);   // lift 10 cm
  move(q_lift, q_lift, 0.5, 0.0);    // hold
  const double lifted = d->xpos[3 * idx.object_body + 2] - z0;
  EXPECT_GT(lifted, 0.08) << "lifted only " << lifted;
  EXPECT_LT(std::acos(std::min(1.0, d->xmat[9 * idx.object_body + 8])), 10 * sb::kPi / 180);
  const mjtNum* v = d->qvel + idx.object_dof;
  EXPECT_LT(Vector3d(v[0], v[1], v[2]).norm(), 0.02) << "not held still";
}
INSTANTIATE_TEST_SUITE_P(Tabletop, FrictionGrasp,
                         ::testing::Values(GraspCase{"thermos", "cap", 0.02, 0}, GraspCase{"mug", "rim", 0.02, 0},
                                           GraspCase{"saucepan", "handle", 0.02, 1},
                                           GraspCase{"saucepan", "rim", 0.02, 0},
                                           GraspCase{"pot", "handle_pos_x", 0.006, 1},
                                           GraspCase{"pot", "handle_neg_x", 0.006, 1},
                                           GraspCase{"mug", "handle", 0.006, 1},
                                           GraspCase{"thermos", "body", 0.025, 1}),
                         [](const auto& info) {
                           return std::string(info.param.object) + "_" + info.param.affordance;
                         });

TEST(Tabletop, FrontCameraSeesTheReachRegion) {
  // The corners of kReachRegion on the table top, and the top of a thermos at its centre, lie in
  // front of the camera "front" and inside a 4:3 image with its fovy (MuJoCo: the camera looks
  // down its -z, y up).
  sb::MjModelPtr m = sb::load_tabletop(spec_for("thermos"));
  sb::MjDataPtr d(mj_makeData(m.get()));
  mj_forward(m.get(), d.get());
  const int c = mj_name2id(m.get(), mjOBJ_CAMERA, sb::kFrontCamera);
  ASSERT_GE(c, 0);
  Matrix3d R;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) R(r, k) = d->cam_xmat[9 * c + 3 * r + k];
  const Vector3d pos(d->cam_xpos[3 * c], d->cam_xpos[3 * c + 1], d->cam_xpos[3 * c + 2]);
  const double tan_half_y = std::tan(m->cam_fovy[c] * sb::kPi / 360), tan_half_x = tan_half_y * 4.0 / 3.0;
  const auto& g = sb::kReachRegion;
  for (const Vector3d& w : {Vector3d(g.x_min, g.y_min, 0), Vector3d(g.x_min, g.y_max, 0), Vector3d(g.x_max, g.y_min, 0),
                            Vector3d(g.x_max, g.y_max, 0), Vector3d(0.30, 0, 0.25)}) {
    const Vector3d p = R.transpose() * (w - pos);
    ASSERT_LT(p.z(), 0) << "behind the camera: " << w.transpose();
    EXPECT_LT(std::abs(p.x() / -p.z()), tan_half_x) << w.transpose();
    EXPECT_LT(std::abs(p.y() / -p.z()), tan_half_y) << w.transpose();
  }
  // Image right is mostly world +x (the camera looks across the table from beside the robot's base,
  // the robot on the left).
  EXPECT_GT(R.col(0).x(), 0.85);
  EXPECT_NEAR(R.col(0).z(), 0.0, 1e-9);
}
