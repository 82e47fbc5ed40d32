#include "spacevla/sim_backend/ur3_model.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>

#ifndef SPACEVLA_ASSETS_DIR
#error "SPACEVLA_ASSETS_DIR must be defined by CMake"
#endif

namespace spacevla::sim_backend {

Eigen::Isometry3d ur3_dh_link(int i, double q) {
  if (i < 0 || i > 5) throw std::out_of_range("ur3_dh_link: row " + std::to_string(i) + " is not 0..5");
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.rotate(Eigen::AngleAxisd(q, Eigen::Vector3d::UnitZ()));
  t.translate(Eigen::Vector3d(kUr3DhA[i], 0.0, kUr3DhD[i]));
  t.rotate(Eigen::AngleAxisd(kUr3DhAlpha[i], Eigen::Vector3d::UnitX()));
  return t;
}

Eigen::Isometry3d ur3_dh_fk(const JointVector& q) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 6; ++i) t = t * ur3_dh_link(i, q[i]);
  return t;
}

const Eigen::Isometry3d& kT_flangeDh_flangeSite() {
  static const Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  return t;
}

double gripper_width_from_ctrl(double ctrl) { return kGripperMaxWidth * std::clamp(ctrl, 0.0, 1.0); }
double gripper_ctrl_from_width(double width) { return std::clamp(width / kGripperMaxWidth, 0.0, 1.0); }

std::string default_ur3_path() { return std::string(SPACEVLA_ASSETS_DIR) + "/robots/ur3.xml"; }

MjModelPtr load_mjcf(const std::string& path) {
  const std::string prefix = "cannot load MJCF '" + path + "': ";
  if (!std::ifstream(path).good()) throw MjcfLoadError(prefix + "file does not exist or is not readable");
  char error[1024] = {0};
  mjModel* m = mj_loadXML(path.c_str(), nullptr, error, sizeof(error));
  if (!m) {
    std::string text = error[0] ? std::string(error) : std::string("unknown MuJoCo error");
    throw MjcfLoadError(prefix + text);
  }
  return MjModelPtr(m);
}

namespace {
int require_id(const mjModel* m, mjtObj type, const char* name, const char* what) {
  const int id = mj_name2id(m, type, name);
  if (id < 0) throw std::runtime_error(std::string("UR3 model has no ") + what + " named '" + name + "'");
  return id;
}

Eigen::Isometry3d pose_from(const mjtNum* pos, const mjtNum* mat) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = mat[3 * i + j];  // MuJoCo xmat is row-major
  t.linear() = r;
  t.translation() = Eigen::Vector3d(pos[0], pos[1], pos[2]);
  return t;
}
}  // namespace

Ur3Indices Ur3Indices::find(const mjModel* m) {
  Ur3Indices idx;
  for (int i = 0; i < 6; ++i) {
    idx.arm_joint[i] = require_id(m, mjOBJ_JOINT, kArmJointNames[i], "joint");
    idx.arm_qpos[i] = m->jnt_qposadr[idx.arm_joint[i]];
    idx.arm_dof[i] = m->jnt_dofadr[idx.arm_joint[i]];
    idx.arm_actuator[i] = require_id(m, mjOBJ_ACTUATOR, kArmActuatorNames[i], "actuator");
  }
  idx.finger_joint[0] = require_id(m, mjOBJ_JOINT, kFingerLeftJoint, "joint");
  idx.finger_joint[1] = require_id(m, mjOBJ_JOINT, kFingerRightJoint, "joint");
  for (int k = 0; k < 2; ++k) idx.finger_qpos[k] = m->jnt_qposadr[idx.finger_joint[k]];
  idx.gripper_actuator = require_id(m, mjOBJ_ACTUATOR, kGripperActuator, "actuator");
  idx.flange_site = require_id(m, mjOBJ_SITE, kFlangeSite, "site");
  idx.tcp_site = require_id(m, mjOBJ_SITE, kTcpSite, "site");
  idx.pad_geom[0] = require_id(m, mjOBJ_GEOM, kPadLeftGeom, "geom");
  idx.pad_geom[1] = require_id(m, mjOBJ_GEOM, kPadRightGeom, "geom");
  return idx;
}

Eigen::Isometry3d site_pose(const mjData* d, int site_id) {
  return pose_from(d->site_xpos + 3 * site_id, d->site_xmat + 9 * site_id);
}

Eigen::Isometry3d geom_pose(const mjData* d, int geom_id) {
  return pose_from(d->geom_xpos + 3 * geom_id, d->geom_xmat + 9 * geom_id);
}

Ur3Model::Ur3Model(const std::string& path) : model_(load_mjcf(path)) {
  idx_ = Ur3Indices::find(model_.get());
  data_.reset(mj_makeData(model_.get()));
  if (!data_) throw MjcfLoadError("cannot allocate mjData for '" + path + "'");
  mj_forward(model_.get(), data_.get());
}

JointVector Ur3Model::arm_qpos() const {
  JointVector q{};
  for (int i = 0; i < 6; ++i) q[i] = data_->qpos[idx_.arm_qpos[i]];
  return q;
}

void Ur3Model::set_arm_qpos(const JointVector& q) {
  for (int i = 0; i < 6; ++i) data_->qpos[idx_.arm_qpos[i]] = q[i];
}

void Ur3Model::set_arm_ctrl(const JointVector& q_target) {
  for (int i = 0; i < 6; ++i) data_->ctrl[idx_.arm_actuator[i]] = q_target[i];
}

void Ur3Model::set_gripper_ctrl(double ctrl) {
  data_->ctrl[idx_.gripper_actuator] = std::clamp(ctrl, 0.0, 1.0);
}

void Ur3Model::kinematics() { mj_kinematics(model_.get(), data_.get()); }
void Ur3Model::forward() { mj_forward(model_.get(), data_.get()); }
void Ur3Model::step(int n) {
  for (int i = 0; i < n; ++i) mj_step(model_.get(), data_.get());
}

Eigen::Isometry3d Ur3Model::flange_pose() const { return site_pose(data_.get(), idx_.flange_site); }
Eigen::Isometry3d Ur3Model::tcp_pose() const { return site_pose(data_.get(), idx_.tcp_site); }

double gripper_opening(const mjData* d, const Ur3Indices& idx) {
  const double pad_distance =
      (geom_pose(d, idx.pad_geom[0]).translation() - geom_pose(d, idx.pad_geom[1]).translation()).norm();
  return std::clamp((pad_distance - 2.0 * kPadHalfThickness) / kGripperMaxWidth, 0.0, 1.0);
}

double Ur3Model::pad_gap() const {
  const Eigen::Isometry3d l = geom_pose(data_.get(), idx_.pad_geom[0]);
  const Eigen::Isometry3d r = geom_pose(data_.get(), idx_.pad_geom[1]);
  // The pads close along their common local y axis; the gap is the centre distance along it minus
  // the two half-thicknesses.
  const Eigen::Vector3d axis = l.linear().col(1);
  return std::abs(axis.dot(l.translation() - r.translation())) - 2 * kPadHalfThickness;
}

}  // namespace spacevla::sim_backend
