#include "spacevla/sim_backend/expert.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

namespace spacevla::sim_backend {

namespace {

using Eigen::Isometry3d;
using Eigen::Matrix3d;
using Eigen::Vector3d;

constexpr double kRimDepth = 0.015;         // tcp below the rim top (pads straddle the wall)
constexpr double kTopHandleDepth = 0.02;    // saucepan handle, from above
constexpr double kCapDepth = 0.01;
constexpr double kSideHandleDepth = 0.006;  // loop handles, from the side
constexpr double kBodyDepth = 0.025;        // thermos body, from the side
constexpr double kSideToolZ = 0.7;          // |tool z . world z| below this: a side grasp
constexpr double kSideApproachZ = 0.3;      // a grasp site whose approach's object-frame z is below this: a side site

// Per-component extrinsic RPY of R = Rz(yaw) Ry(pitch) Rx(roll) (the controller's composition).
Vector3d rpy_of(const Matrix3d& R) {
  const double roll = std::atan2(R(2, 1), R(2, 2));
  const double pitch = std::asin(std::clamp(-R(2, 0), -1.0, 1.0));
  const double yaw = std::atan2(R(1, 0), R(0, 0));
  return {roll, pitch, yaw};
}

Matrix3d rot_of_rpy(const Vector3d& rpy) {
  return (Eigen::AngleAxisd(rpy.z(), Vector3d::UnitZ()) * Eigen::AngleAxisd(rpy.y(), Vector3d::UnitY()) *
          Eigen::AngleAxisd(rpy.x(), Vector3d::UnitX()))
      .toRotationMatrix();
}

}  // namespace

const char* expert_phase_name(ExpertPhase phase) {
  switch (phase) {
    case ExpertPhase::kRise: return "rise";
    case ExpertPhase::kTransit: return "transit";
    case ExpertPhase::kTurn: return "turn";
    case ExpertPhase::kPregrasp: return "pregrasp";
    case ExpertPhase::kApproach: return "approach";
    case ExpertPhase::kClose: return "close";
    case ExpertPhase::kLift: return "lift";
    case ExpertPhase::kCarry: return "carry";
    case ExpertPhase::kLower: return "lower";
    case ExpertPhase::kRelease: return "release";
    case ExpertPhase::kRetreat: return "retreat";
    case ExpertPhase::kRetreatUp: return "retreat_up";
    case ExpertPhase::kDone: return "done";
  }
  return "?";
}

ExpertGrasp expert_grasp_for(const mjModel* m, const TabletopIndices& idx, const std::string& affordance) {
  const auto it = idx.grasp_sites.find(affordance);
  if (it == idx.grasp_sites.end()) {
    std::string known;
    for (const auto& [name, s] : idx.grasp_sites) known += (known.empty() ? "" : ", ") + name;
    throw std::invalid_argument("unknown grasp affordance '" + affordance + "' (known: " + known + ")");
  }
  const int s = it->second;
  ExpertGrasp g;
  const Eigen::Quaterniond q(m->site_quat[4 * s], m->site_quat[4 * s + 1], m->site_quat[4 * s + 2],
                             m->site_quat[4 * s + 3]);
  g.T_object_grasp.linear() = q.toRotationMatrix();
  g.T_object_grasp.translation() = Vector3d(m->site_pos[3 * s], m->site_pos[3 * s + 1], m->site_pos[3 * s + 2]);
  const Vector3d approach = g.T_object_grasp.linear().col(2), p = g.T_object_grasp.translation();
  const bool top_down = approach.z() > 0.7;
  const bool handle = affordance.find("handle") != std::string::npos;
  const Vector3d radial = Vector3d(p.x(), p.y(), 0);
  auto perp = [&](Vector3d c) {  // c made perpendicular to the approach, unit; zero if degenerate
    c -= c.dot(approach) * approach;
    return c.norm() > 1e-6 ? Vector3d(c.normalized()) : Vector3d::Zero();
  };
  if (top_down) {
    if (radial.norm() < 0.01) {  // on the axis (cap): any closing direction
      g.closing_axis_object = Vector3d::Zero();
      g.depth_m = kCapDepth;
    } else if (handle) {  // across the tube, which runs radially
      g.closing_axis_object = perp(Vector3d::UnitZ().cross(radial));
      g.depth_m = kTopHandleDepth;
    } else {  // rim: across the wall
      g.closing_axis_object = perp(radial);
      g.depth_m = kRimDepth;
    }
  } else {  // from the side: across the vertical handle tube or the body
    g.closing_axis_object = perp(Vector3d::UnitZ().cross(approach));
    g.depth_m = handle ? kSideHandleDepth : kBodyDepth;
    g.pitch_side_approach = handle;
  }
  return g;
}

ScriptedExpert::ScriptedExpert(const mjModel* m, const TabletopIndices& idx, const ExpertGrasp& grasp,
                               const Eigen::Vector3d& p_world_place, ExpertConfig config)
    : m_(m), idx_(idx), grasp_(grasp), p_world_place_(p_world_place), cfg_(config) {
  if (!m_) throw std::invalid_argument("ScriptedExpert: null mjModel");
  if (!p_world_place_.allFinite()) throw std::invalid_argument("ScriptedExpert: non-finite place point");
  if (std::abs(grasp_.T_object_grasp.linear().determinant() - 1.0) > 1e-6)
    throw std::invalid_argument("ScriptedExpert: T_object_grasp is not a rotation");
  if (!(cfg_.side_pitch_rad >= 0 && cfg_.side_pitch_rad < std::asin(kSideToolZ)))
    throw std::invalid_argument("ScriptedExpert: side_pitch_rad must be in [0, asin(0.7)) (a side grasp stays one)");
  // A side handle (approach horizontal in the object frame): turn the approach up about the closing
  // axis (approach x object z, across the tube), so the tool points that far below horizontal. The
  // closing axis and the grasp point stay.
  const Vector3d approach_object = grasp_.T_object_grasp.linear().col(2);
  if (grasp_.pitch_side_approach && std::abs(approach_object.z()) < kSideApproachZ && cfg_.side_pitch_rad > 0) {
    const Vector3d axis = approach_object.cross(Vector3d::UnitZ()).normalized();
    grasp_.T_object_grasp.linear() =
        Eigen::AngleAxisd(cfg_.side_pitch_rad, axis).toRotationMatrix() * grasp_.T_object_grasp.linear();
  }
  if (cfg_.max_step_m <= 0 || cfg_.max_step_m > 0.05 || cfg_.max_rot_rad <= 0 || cfg_.max_rot_rad > 0.2 ||
      cfg_.max_tilt_rad <= 0 || cfg_.max_tilt_rad > 0.2)
    throw std::invalid_argument("ScriptedExpert: step limits must be in (0, 0.05] m and (0, 0.2] rad");
  if (!(cfg_.place_align_tol_m > 0 && cfg_.place_align_tol_m <= cfg_.place_retry_m))
    throw std::invalid_argument("ScriptedExpert: place_align_tol_m must be in (0, place_retry_m]");
  const int c = idx_.object_center_site;
  if (m_->site_bodyid[c] != idx_.object_body)
    throw std::invalid_argument("ScriptedExpert: object_center is not on the object body");
  p_object_centre_ = Vector3d(m_->site_pos[3 * c], m_->site_pos[3 * c + 1], m_->site_pos[3 * c + 2]);
  double top = -1e9, bottom = 1e9;
  for (int g : idx_.object_collision_geoms) {
    const double z = m_->geom_pos[3 * g + 2];
    const Eigen::Quaterniond q(m_->geom_quat[4 * g], m_->geom_quat[4 * g + 1], m_->geom_quat[4 * g + 2],
                               m_->geom_quat[4 * g + 3]);
    const Matrix3d R = q.toRotationMatrix();
    const mjtNum* s = m_->geom_size + 3 * g;
    double h;
    if (m_->geom_type[g] == mjGEOM_BOX)
      h = std::abs(R(2, 0)) * s[0] + std::abs(R(2, 1)) * s[1] + std::abs(R(2, 2)) * s[2];
    else if (m_->geom_type[g] == mjGEOM_CAPSULE)
      h = std::abs(R(2, 2)) * s[1] + s[0];
    else
      h = m_->geom_rbound[g];
    top = std::max(top, z + h);
    bottom = std::min(bottom, z - h);
  }
  object_top_z_ = top;
  object_bottom_z_ = bottom;
  reset();
}

void ScriptedExpert::reset() {
  phase_ = ExpertPhase::kRise;
  started_ = false;
  steps_ = 0;
  phase_steps_ = 0;
  have_R_grasp_ = false;
  gripper_ = 1.0;
  lifted_steps_ = 0;
  lifted_enough_ = false;
  untouched_steps_ = 0;
  recoveries_ = 0;
}

void ScriptedExpert::enter(ExpertPhase p) {
  phase_ = p;
  phase_steps_ = 0;
}

Isometry3d ScriptedExpert::object_pose(const mjData* d) const {
  const int b = idx_.object_body;
  Isometry3d T = Isometry3d::Identity();
  Matrix3d R;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) R(r, k) = d->xmat[9 * b + 3 * r + k];
  T.linear() = R;
  T.translation() = Vector3d(d->xpos[3 * b], d->xpos[3 * b + 1], d->xpos[3 * b + 2]);
  return T;
}

Vector3d ScriptedExpert::object_centre_world(const mjData* d) const { return object_pose(d) * p_object_centre_; }

bool ScriptedExpert::object_touches_table(const mjData* d) const {
  for (int i = 0; i < d->ncon; ++i) {
    const int b1 = m_->geom_bodyid[d->contact[i].geom1], b2 = m_->geom_bodyid[d->contact[i].geom2];
    if ((b1 == idx_.object_body && b2 == idx_.table_body) || (b2 == idx_.object_body && b1 == idx_.table_body))
      return true;
  }
  return false;
}

bool ScriptedExpert::robot_touches_object(const mjData* d) const {
  for (int i = 0; i < d->ncon; ++i) {
    const int b1 = m_->geom_bodyid[d->contact[i].geom1], b2 = m_->geom_bodyid[d->contact[i].geom2];
    const int other = b1 == idx_.object_body ? b2 : b2 == idx_.object_body ? b1 : -1;
    if (other > 0 && other != idx_.table_body) return true;  // body 0 is the world (floor)
  }
  return false;
}

std::array<bool, 2> ScriptedExpert::pad_contacts(const mjData* d) const {
  std::array<bool, 2> touch{false, false};
  for (int i = 0; i < d->ncon; ++i) {
    const int g1 = d->contact[i].geom1, g2 = d->contact[i].geom2;
    const bool object1 = m_->geom_bodyid[g1] == idx_.object_body, object2 = m_->geom_bodyid[g2] == idx_.object_body;
    if (object1 == object2) continue;
    const int other = object1 ? g2 : g1;
    for (int pad = 0; pad < 2; ++pad) touch[pad] = touch[pad] || other == idx_.robot.pad_geom[pad];
  }
  return touch;
}

Matrix3d ScriptedExpert::grasp_rotation(const Isometry3d& T_world_grasp) const {
  const Vector3d z = -T_world_grasp.linear().col(2);
  const Vector3d y_ref = have_R_grasp_ ? Vector3d(R_grasp_.col(1)) : Vector3d(T_world_tcpCmd_.linear().col(1));
  Vector3d y;
  if (grasp_.closing_axis_object.squaredNorm() > 0) {
    // The object frame's closing axis in the world (T_world_grasp = T_world_object * T_object_grasp).
    const Matrix3d R_world_object = T_world_grasp.linear() * grasp_.T_object_grasp.linear().transpose();
    y = R_world_object * grasp_.closing_axis_object;
  } else {
    y = y_ref;
  }
  y -= y.dot(z) * z;
  if (y.norm() < 1e-6) y = z.unitOrthogonal();
  y.normalize();
  if (y.dot(y_ref) < 0) y = -y;
  Matrix3d R;
  R.col(0) = y.cross(z);
  R.col(1) = y;
  R.col(2) = z;
  return R;
}

Matrix3d ScriptedExpert::side_tilt_goal(Matrix3d* R_grasp, double radial_rad, const Matrix3d& R_now) {
  Matrix3d& R = *R_grasp;
  const double target = std::atan2(R(1, 2), R(0, 2));
  const double delta = std::remainder(target - (radial_rad + cfg_.side_tilt_rad), 2 * kPi);
  const Matrix3d R_turn = Eigen::AngleAxisd(-delta, Vector3d::UnitZ()).toRotationMatrix();
  // The pads are symmetric under a half turn about the tool axis, so the closing axis has two signs.
  // grasp_rotation() picks the one nearest the current tool y AT THE GRASP POSE, but the tool goes
  // to the tilt pose first: for handles facing more than ~90 deg away from the tilt direction that
  // sign adds a half turn about the tool axis to the tilt, and the tilt's rotation (the labels a
  // policy learns from) jumps between unrelated axes as the handle turns. Choosing the sign on the
  // tilt pose makes the tilt the same from the same start for every handle; the turn (about world
  // z) then carries the sign to the grasp.
  if ((R_turn * R.col(1)).dot(R_now.col(1)) < 0) {
    R.col(0) = -R.col(0);
    R.col(1) = -R.col(1);
  }
  R_grasp_ = R;
  have_R_grasp_ = true;
  return R_turn * R;
}

bool ScriptedExpert::executable(const Action& a) const {
  if (!controller_) return true;
  const StepResult r = controller_->preview(a);
  if (!r.executed_as_given()) return false;
  // The commanded tcp motion (FK of the joint command before -> after) must be the action: near a
  // singularity the damped IK leaves the command a fraction of a millimetre off the target, which is
  // fine as long as this step does not change that offset.
  const Isometry3d expected = compose_action(controller_->T_world_tcpCommand(), a);
  return (expected.translation() - r.T_world_tcpCommand.translation()).norm() <= cfg_.ik_converged_m &&
         Eigen::AngleAxisd(expected.linear().transpose() * r.T_world_tcpCommand.linear()).angle() <= cfg_.ik_converged_rad;
}

bool ScriptedExpert::move_towards(const Vector3d& p_goal, const Matrix3d& R_goal, double step_m, Action& a) {
  Vector3d dp_goal = p_goal - T_world_tcpCmd_.translation();
  const double n = dp_goal.norm();
  const double step = std::min(step_m, cfg_.max_step_m);
  Eigen::AngleAxisd err(R_goal * T_world_tcpCmd_.linear().transpose());
  double angle = err.angle();
  if (angle > kPi) angle -= 2 * kPi;
  // The step towards the goal, shrunk (halved, up to max_shrinks times) until the controller executes
  // it exactly within this control step: the recorded action is then the motion that follows. If no
  // fraction of it is executable (the goal lies past a joint limit or the workspace edge, so that even
  // a sliver re-anchors), the full step is sent: the controller then moves as far as it can (and
  // says so, StepResult::target_reanchored), which is how such a goal is still approached.
  Vector3d dp, rpy;
  double step_angle = 0;
  auto propose = [&](double scale) {
    const double step_s = scale * step, rot_s = scale * cfg_.max_rot_rad;
    const Vector3d rot_limit = scale * Vector3d(cfg_.max_tilt_rad, cfg_.max_tilt_rad, cfg_.max_rot_rad);
    if (!cfg_.per_component_limits) {
      dp = n > step_s ? Vector3d(dp_goal * (step_s / n)) : dp_goal;
      step_angle = std::clamp(angle, -rot_s, rot_s);
      rpy = rpy_of(Eigen::AngleAxisd(step_angle, err.axis()).toRotationMatrix());
    } else {
      // Straight on along the same line and the same rotation axis, as far as the largest
      // component allows; that component lands exactly on the limit.
      int k;
      const double largest = dp_goal.cwiseAbs().maxCoeff(&k);
      dp = dp_goal;
      if (largest > step_s) {
        dp *= step_s / largest;
        dp[k] = std::copysign(step_s, dp_goal[k]);
      }
      step_angle = angle;
      rpy = rpy_of(Eigen::AngleAxisd(step_angle, err.axis()).toRotationMatrix());
      if (rpy.cwiseAbs().cwiseQuotient(rot_limit).maxCoeff() > 1) {
        // RPY components are the rotation vector's to first order: rescale the angle until the
        // largest one (relative to its limit) is the limit (three rounds: ~1e-9), then put it there
        // exactly.
        step_angle = 1 / err.axis().cwiseAbs().cwiseQuotient(rot_limit).maxCoeff();
        for (int round = 0; round < 3; ++round) {
          rpy = rpy_of(Eigen::AngleAxisd(step_angle, err.axis()).toRotationMatrix());
          step_angle /= rpy.cwiseAbs().cwiseQuotient(rot_limit).maxCoeff();
        }
        rpy = rpy_of(Eigen::AngleAxisd(step_angle, err.axis()).toRotationMatrix());
        rpy.cwiseAbs().cwiseQuotient(rot_limit).maxCoeff(&k);
        rpy[k] = std::copysign(rot_limit[k], rpy[k]);
      }
    }
    for (int i = 0; i < 3; ++i) {
      a[i] = dp[i];
      a[3 + i] = rpy[i];
    }
  };
  bool found = false;
  double scale = 1;
  for (int shrink = 0; shrink <= cfg_.max_shrinks && !found; ++shrink, scale *= 0.5) {
    propose(scale);
    found = executable(a);
  }
  if (!found) propose(1.0);
  T_world_tcpCmd_.translation() += dp;
  T_world_tcpCmd_.linear() = rot_of_rpy(rpy) * T_world_tcpCmd_.linear();
  return n - dp.norm() <= cfg_.reached_m && std::abs(angle - step_angle) <= cfg_.reached_rad;
}

bool ScriptedExpert::robot_touches_table(const mjData* d) const {
  for (int i = 0; i < d->ncon; ++i) {
    const int b1 = m_->geom_bodyid[d->contact[i].geom1], b2 = m_->geom_bodyid[d->contact[i].geom2];
    const int other = b1 == idx_.table_body ? b2 : b2 == idx_.table_body ? b1 : -1;
    if (other > 0 && other != idx_.object_body && other != idx_.table_body) return true;
  }
  return false;
}

void ScriptedExpert::plan_side_tilt(const mjData* d) {
  // Rehearse the grasp on a copy of the state with the real controller, for each tilt direction in
  // turn; keep the first whose rehearsal lifts the object with both pads on it, no robot-table
  // contact and no re-anchored (unreachable) target; else the best-scoring one. Planning from the
  // measured state, a tilt must also pass a rehearsal whose executed actions carry seeded noise
  // (rehearsal_noise_m / _rad per component): noise can push the arm through its elbow or wrist
  // singularity during the tilt and turn, and some tilt directions pass much closer to them.
  static constexpr double kTiltDeg[] = {90, 45, 135, 0, -45, -90, 180};
  mjData* s = mj_makeData(m_);
  const double rest_z = object_pose(d).translation().z();
  auto rehearse = [&](double tilt_rad, bool noisy, int* bad) {
    mj_copyData(s, m_, d);
    CartesianController ctrl(m_, s);
    ScriptedExpert sim(*this);
    sim.rehearsal_ = true;
    sim.cfg_.side_tilt_rad = tilt_rad;
    sim.controller_ = controller_ ? &ctrl : nullptr;  // rehearse as the episode will run
    sim.reset();
    std::mt19937_64 rng(0x5eed + static_cast<uint64_t>(std::lround(tilt_rad * 1000) + 10000));
    std::normal_distribution<double> noise(0.0, 1.0);
    const CartesianControllerConfig& limits = ctrl.config();
    for (int k = 0; k < cfg_.rehearsal_steps; ++k) {
      Action a = sim.act(s);
      if (noisy) {
        for (int i = 0; i < 3; ++i)
          a[i] = std::clamp(a[i] + cfg_.rehearsal_noise_m * noise(rng), -limits.max_translation_m, limits.max_translation_m);
        for (int i = 3; i < 6; ++i)
          a[i] = std::clamp(a[i] + cfg_.rehearsal_noise_rad * noise(rng), -limits.max_rotation_rad, limits.max_rotation_rad);
      }
      const StepResult r = ctrl.step(a);
      *bad += r.target_reanchored ? 1 : 0;
      *bad += robot_touches_table(s) ? 10 : 0;
      if (sim.phase() == ExpertPhase::kCarry) return object_pose(s).translation().z() - rest_z > 0.05;
    }
    return false;
  };
  const bool with_noise = cfg_.plan_from_measured && (cfg_.rehearsal_noise_m > 0 || cfg_.rehearsal_noise_rad > 0);
  double best_tilt = cfg_.side_tilt_rad, best_score = -1e18;
  for (double deg : kTiltDeg) {
    const double tilt_rad = deg * kPi / 180;
    int bad = 0;
    bool lifted = rehearse(tilt_rad, false, &bad);
    if (with_noise && lifted && bad == 0) lifted = rehearse(tilt_rad, true, &bad);
    const double score = (lifted ? 1e6 : 0) - bad;
    if (score > best_score) {
      best_score = score;
      best_tilt = tilt_rad;
    }
    if (lifted && bad == 0) break;
  }
  mj_deleteData(s);
  cfg_.side_tilt_rad = best_tilt;
}

double ScriptedExpert::horizontal_extent(const mjData* d, int g) const {
  // Bound on how far the geom reaches horizontally from its centre (a turn about z keeps it).
  const mjtNum* R = d->geom_xmat + 9 * g;  // row-major, columns = the geom's axes in the world
  auto col_xy = [R](int i) { return std::hypot(R[i], R[3 + i]); };
  const mjtNum* sz = m_->geom_size + 3 * g;
  if (m_->geom_type[g] == mjGEOM_BOX) return sz[0] * col_xy(0) + sz[1] * col_xy(1) + sz[2] * col_xy(2);
  if (m_->geom_type[g] == mjGEOM_CAPSULE) return sz[0] + sz[1] * col_xy(2);
  return m_->geom_rbound[g];
}

double ScriptedExpert::carry_clearance(const mjData* d, const Vector3d& p_tcp, double psi) const {
  // The carried object turns with the tool about the tcp; its footprint centre ends over the place
  // point. Replaying the carry as move_towards() executes it (translation max_step_m, rotation
  // max_rot_rad per step, each stopping when done), the least horizontal distance of the object's
  // collision geoms (centres less their horizontal extent) from the base axis over its steps, less
  // base_keepout_m.
  const Vector3d foot = object_pose(d) * Vector3d(p_object_centre_.x(), p_object_centre_.y(), 0.0);
  const Vector3d tcp_end =
      p_world_place_ - Eigen::AngleAxisd(psi, Vector3d::UnitZ()).toRotationMatrix() * (foot - p_tcp);
  const Vector3d move(tcp_end.x() - p_tcp.x(), tcp_end.y() - p_tcp.y(), 0.0);
  const int n = std::max(1, static_cast<int>(std::ceil(std::max(move.norm() / cfg_.max_step_m,
                                                                std::abs(psi) / cfg_.max_rot_rad))));
  double worst = 1e9;
  for (int i = 1; i <= n; ++i) {
    const double ft = std::min(1.0, i * cfg_.max_step_m / std::max(move.norm(), 1e-9));
    const double fr = std::min(1.0, i * cfg_.max_rot_rad / std::max(std::abs(psi), 1e-9));
    const Matrix3d R = Eigen::AngleAxisd(fr * psi, Vector3d::UnitZ()).toRotationMatrix();
    const Vector3d tcp = p_tcp + ft * move;
    for (int g : idx_.object_collision_geoms) {
      const Vector3d pg(d->geom_xpos[3 * g], d->geom_xpos[3 * g + 1], d->geom_xpos[3 * g + 2]);
      const Vector3d q = tcp + R * (pg - p_tcp);
      worst = std::min(worst, q.head<2>().norm() - horizontal_extent(d, g));
    }
  }
  return worst - cfg_.base_keepout_m;
}

double ScriptedExpert::carry_yaw(const mjData* d, const Vector3d& p_tcp, double psi0) const {
  if (carry_clearance(d, p_tcp, psi0) >= 0) return psi0;
  const Vector3d foot = object_pose(d) * Vector3d(p_object_centre_.x(), p_object_centre_.y(), 0.0);
  double best = psi0, best_clear = carry_clearance(d, p_tcp, psi0);
  for (int k : {1, -1, 2, -2, 3, -3, 4}) {
    // move_towards() turns the short way: keep |psi| < pi so that the replay matches.
    const double psi = std::remainder(psi0 + k * kPi / 4, 2 * kPi);
    if (std::abs(psi) > 0.9 * kPi) continue;
    const Vector3d tcp_end =
        p_world_place_ - Eigen::AngleAxisd(psi, Vector3d::UnitZ()).toRotationMatrix() * (foot - p_tcp);
    const double r = tcp_end.head<2>().norm();
    if (r < cfg_.carry_tcp_min_r_m || r > cfg_.carry_tcp_max_r_m) continue;  // keep the tcp in reach
    const double clear = carry_clearance(d, p_tcp, psi);
    if (clear > best_clear + 1e-3) {
      best_clear = clear;
      best = psi;
    }
  }
  return best;
}

Action ScriptedExpert::act(const mjData* d) {
  if (cfg_.plan_from_measured) return act_measured(d);
  const Isometry3d T_meas = site_pose(d, idx_.robot.tcp_site);
  if (!started_) {
    if (!rehearsal_ && cfg_.rehearse_side_grasps &&
        std::abs((object_pose(d) * grasp_.T_object_grasp).linear()(2, 2)) < kSideToolZ)
      plan_side_tilt(d);
    T_world_tcpCmd_ = T_meas;
    started_ = true;
  } else {
    const double dp = (T_meas.translation() - T_world_tcpCmd_.translation()).norm();
    const double dr = Eigen::AngleAxisd(T_meas.linear() * T_world_tcpCmd_.linear().transpose()).angle();
    // Before the gripper can touch anything (open, still travelling to the pre-grasp) the servos
    // track the commanded target within ~2 mm, so a larger gap means the controller re-anchored an
    // unreachable target (e.g. in the first steps from the start pose) and the integrated command no
    // longer describes where the controller aims: re-sync tightly. Otherwise a 2 cm offset stays
    // (it did: seed 1018), and the 7.5 mm per-side clearance of the open pads around the thermos
    // body is lost, the pads knock it over while approaching. In contact phases (approach onwards:
    // pads pressing, a payload sagging the arm) the loose resync_m / resync_rad apply.
    const bool free_space = phase_ == ExpertPhase::kRise || phase_ == ExpertPhase::kTransit ||
                            phase_ == ExpertPhase::kTurn || phase_ == ExpertPhase::kPregrasp;
    const double tol_m = free_space ? cfg_.resync_free_m : cfg_.resync_m;
    const double tol_rad = free_space ? cfg_.resync_free_rad : cfg_.resync_rad;
    if (dp > tol_m || dr > tol_rad) T_world_tcpCmd_ = T_meas;
  }
  const Isometry3d T_world_object = object_pose(d);
  if (steps_ == 0) rest_z_ = T_world_object.translation().z();
  const bool held_up = gripper_ < 0.5 && T_world_object.translation().z() - rest_z_ >= cfg_.min_lifted_m;
  lifted_steps_ = held_up ? lifted_steps_ + 1 : 0;
  const Isometry3d T_world_grasp = T_world_object * grasp_.T_object_grasp;
  const Vector3d approach = T_world_grasp.linear().col(2);
  const bool side = std::abs(approach.z()) < kSideToolZ;
  const Vector3d p_tcp_grasp = T_world_grasp.translation() - grasp_.depth_m * approach;
  // Side grasps come in diagonally from above-out (pregrasp_side_m along the approach, as much up):
  // straight out along an approach that faces the robot would fold the arm near its base.
  const Vector3d p_pre = side ? Vector3d(p_tcp_grasp + cfg_.pregrasp_side_m * (approach + Vector3d::UnitZ()))
                              : Vector3d(p_tcp_grasp + cfg_.pregrasp_m * approach);
  // Transit height: the tool clears the object's top. Side grasps need less: the tilted gripper
  // hangs at most ~2 cm below the tcp, and descending to the pre-grasp its open pads straddle the
  // part; a lower transit keeps the horizontal tool within the UR3's reach.
  const double z_safe = T_world_object.translation().z() + object_top_z_ +
                        (side ? cfg_.side_clearance_m : cfg_.clearance_m);
  const Matrix3d& R_cmd = T_world_tcpCmd_.linear();
  const Vector3d p_cmd = T_world_tcpCmd_.translation();

  Action a{0, 0, 0, 0, 0, 0, gripper_};
  auto run = [&](const Vector3d& p, const Matrix3d& R, double step) { return move_towards(p, R, step, a); };
  bool reached = false;
  switch (phase_) {
    case ExpertPhase::kRise:
      if (p_cmd.z() >= z_safe - 1e-6) {
        enter(ExpertPhase::kTransit);
      } else {
        reached = run(Vector3d(p_cmd.x(), p_cmd.y(), z_safe), R_cmd, cfg_.max_step_m);
        if (reached) enter(ExpertPhase::kTransit);
        break;
      }
      [[fallthrough]];
    case ExpertPhase::kTransit: {
      Matrix3d R = grasp_rotation(T_world_grasp);
      R_grasp_ = R;
      have_R_grasp_ = true;
      const Vector3d p_goal(p_pre.x(), p_pre.y(), std::max(z_safe, p_pre.z()));
      if (std::abs(R.col(2).z()) < kSideToolZ) {
        // Side grasp: tilt the tool first towards the horizontal direction 90 deg counter-clockwise
        // from the radial one (base -> tcp), which keeps the UR3's wrist ABOVE the tool (tilting
        // straight towards an outward direction can fold the wrist under it, into the table), then
        // turn it about the world z axis (phase turn).
        const Matrix3d R_tilt = side_tilt_goal(&R, std::atan2(p_cmd.y(), p_cmd.x()), R_cmd);
        reached = run(p_goal, R_tilt, cfg_.max_step_m);
        if (reached) enter(ExpertPhase::kTurn);
      } else {
        reached = run(p_goal, R, cfg_.max_step_m);
        if (reached) enter(ExpertPhase::kPregrasp);
      }
      break;
    }
    case ExpertPhase::kTurn: {
      R_grasp_ = grasp_rotation(T_world_grasp);
      reached = run(Vector3d(p_pre.x(), p_pre.y(), std::max(z_safe, p_pre.z())), R_grasp_, cfg_.max_step_m);
      if (reached) enter(ExpertPhase::kPregrasp);
      break;
    }
    case ExpertPhase::kPregrasp: {
      R_grasp_ = grasp_rotation(T_world_grasp);
      reached = run(p_pre, R_grasp_, cfg_.max_step_m);
      if (reached) enter(ExpertPhase::kApproach);
      break;
    }
    case ExpertPhase::kApproach: {
      R_grasp_ = grasp_rotation(T_world_grasp);
      const double dist = (p_tcp_grasp - p_cmd).norm();
      reached = run(p_tcp_grasp, R_grasp_, dist < cfg_.slow_zone_m ? cfg_.slow_step_m : cfg_.max_step_m);
      if (reached && ++phase_steps_ > cfg_.settle_steps) enter(ExpertPhase::kClose);
      break;
    }
    case ExpertPhase::kClose:
      gripper_ = 0.0;
      a[6] = gripper_;
      if (++phase_steps_ >= cfg_.close_steps) {
        p_goal_ = p_cmd + Vector3d(0, 0, cfg_.lift_m);
        enter(ExpertPhase::kLift);
      }
      break;
    case ExpertPhase::kLift:
      reached = run(p_goal_, R_cmd, 0.5 * cfg_.max_step_m);
      if (reached) {
        // Side grasps and long levers (saucepan handle): carry the grasp configuration turned about
        // the robot's base axis by the angle between the object centre and the place point (as a
        // joint-1 turn would), so the arm keeps the posture that reached the grasp instead of
        // folding near its base or overreaching.
        R_carry_ = T_world_tcpCmd_.linear();
        const Vector3d c = object_centre_world(d);
        const double lever = (c - T_meas.translation()).head<2>().norm();
        double psi = 0;
        if (side || lever > cfg_.long_lever_m)
          psi = std::remainder(std::atan2(p_world_place_.y(), p_world_place_.x()) - std::atan2(c.y(), c.x()),
                               2 * kPi);
        // Top-down grasps may turn the tool about its (vertical) axis freely (wrist 3): if the
        // carried object would pass or end within base_keepout_m of the robot's base axis (the
        // saucepan's 0.26 m handle swept into the shoulder motor, seed 1040), turn it instead by the
        // candidate (psi + k pi/4) that keeps it farthest away, the tcp staying in reach.
        if (!side) psi = carry_yaw(d, T_meas.translation(), psi);
        R_carry_ = Eigen::AngleAxisd(psi, Vector3d::UnitZ()).toRotationMatrix() * R_carry_;
        enter(ExpertPhase::kCarry);
      }
      break;
    case ExpertPhase::kCarry:
    case ExpertPhase::kLower: {
      // Keep the object's FOOTPRINT centre (the centre's x-y in the object frame, at the bottom,
      // z = 0) over the place point: offset the tcp by its current horizontal offset from the
      // measured tcp. Upright that is the centre's projection; for an object hanging tilted from a
      // handle or rim grip it is where the centre ends once released: the object touches down on
      // its low edge and falls flat about it, which moves the footprint centre by only
      // r (1 - cos tilt), whereas the mid-height centre sits (h / 2) sin tilt off it (2 cm for a
      // thermos tilted 10 deg; placements 3-4 cm off for pots hanging from a handle).
      // An object knocked over onto its side (tilt >= 45 deg) will not fall back onto its base:
      // then its centre is what ends over the point.
      const bool upright = T_world_object.linear()(2, 2) > std::cos(kPi / 4);
      const Vector3d p_foot =
          upright ? Vector3d(T_world_object * Vector3d(p_object_centre_.x(), p_object_centre_.y(), 0.0))
                  : object_centre_world(d);
      const Vector3d offset = p_foot - T_meas.translation();
      Vector3d goal(p_world_place_.x() - offset.x(), p_world_place_.y() - offset.y(), p_cmd.z());
      if (phase_ == ExpertPhase::kCarry) {
        const double dxy = (goal - p_cmd).head<2>().norm();
        reached = run(goal, R_carry_, dxy < cfg_.slow_zone_m ? cfg_.slow_step_m : cfg_.max_step_m);
        // Lower only once the object has been held lifted (>= min_lifted_m above its rest height)
        // for min_lifted_steps in a row: a grasp counts only after it has been held up for a while
        // (TaskRules: 5 cm for 0.5 s), and a short carry with an object hanging tilted from a rim
        // grip (a saucepan lifted 10 cm rises only ~8 cm) used to put it down before that.
        // (An object that never gets that high, e.g. slipping, is lowered after a bounded wait.)
        if (reached && (lifted_steps_ >= cfg_.min_lifted_steps || ++phase_steps_ > cfg_.min_lifted_steps))
          enter(ExpertPhase::kLower);
        break;
      }
      // Lower: the object's bottom down to place_clearance above the table top.
      const double bottom_z = T_world_object.translation().z() + object_bottom_z_;
      const double above = bottom_z - (kTableTopZ + cfg_.place_clearance_m);
      goal.z() = p_cmd.z() - above;
      if (object_touches_table(d) || above <= 1e-3) {
        enter(ExpertPhase::kRelease);
        a = Action{0, 0, 0, 0, 0, 0, gripper_};
        break;
      }
      run(goal, R_cmd, above < cfg_.slow_zone_m ? cfg_.slow_step_m : cfg_.max_step_m);
      break;
    }
    case ExpertPhase::kRelease:
      gripper_ = 1.0;
      a[6] = gripper_;
      if (++phase_steps_ >= cfg_.open_steps) {
        // Back out the way the gripper came: along the approach (tool -z), and up for side grasps.
        p_goal_ = side ? Vector3d(p_cmd + cfg_.pregrasp_side_m * (Vector3d::UnitZ() - R_cmd.col(2)))
                       : Vector3d(p_cmd - cfg_.retreat_m * R_cmd.col(2));
        enter(ExpertPhase::kRetreat);
      }
      break;
    case ExpertPhase::kRetreat:
      reached = run(p_goal_, R_cmd, 0.5 * cfg_.max_step_m);
      if (reached) {
        p_goal_ = T_world_tcpCmd_.translation() + Vector3d(0, 0, cfg_.retreat_up_m);
        enter(ExpertPhase::kRetreatUp);
      }
      break;
    case ExpertPhase::kRetreatUp:
      reached = run(p_goal_, R_cmd, cfg_.max_step_m);
      if (reached) enter(ExpertPhase::kDone);
      break;
    case ExpertPhase::kDone:
      break;
  }
  a[6] = gripper_;
  ++steps_;
  return a;
}

namespace {

double distance_to_segment(const Vector3d& p, const Vector3d& a, const Vector3d& b) {
  const Vector3d ab = b - a;
  const double l2 = ab.squaredNorm();
  const double t = l2 > 0 ? std::clamp((p - a).dot(ab) / l2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).norm();
}

double angle_between(const Matrix3d& R_a, const Matrix3d& R_b) {
  return Eigen::AngleAxisd(R_a * R_b.transpose()).angle();
}

}  // namespace

void ScriptedExpert::recover(const mjData* d) {
  ++recoveries_;
  gripper_ = 1.0;
  have_R_grasp_ = false;  // the grasp orientation is chosen anew (the object may have turned)
  lifted_steps_ = 0;
  lifted_enough_ = false;
  untouched_steps_ = 0;
  // A side grasp's tilt direction was rehearsed from the episode's start: rehearse it from here.
  if (!rehearsal_ && cfg_.rehearse_side_grasps &&
      std::abs((object_pose(d) * grasp_.T_object_grasp).linear()(2, 2)) < kSideToolZ)
    plan_side_tilt(d);
  enter(ExpertPhase::kRise);
}

bool ScriptedExpert::closing_grasps(const mjData* d) const {
  // Rehearse on a copy of the state with a controller of its own (as plan_side_tilt does): close in
  // place, then lift; the episode's mjData is never written.
  mjData* s = mj_makeData(m_);
  mj_copyData(s, m_, d);
  bool grasped = false;
  {
    CartesianController ctrl(m_, s);
    const Isometry3d T0 = object_pose(s);
    for (int k = 0; k < cfg_.close_steps + 2; ++k) ctrl.step(Action{0, 0, 0, 0, 0, 0, 0});
    const int lift_steps = 6;
    for (int k = 0; k < lift_steps; ++k) ctrl.step(Action{0, 0, cfg_.max_step_m, 0, 0, 0, 0});
    const std::array<bool, 2> pads = pad_contacts(s);
    const Isometry3d T1 = object_pose(s);
    // Up in both pads, and not hanging askew (a grasp on the very edge of a rim tilts the object,
    // which then does not stand when it is put down).
    grasped = pads[0] && pads[1] && T1.translation().z() - T0.translation().z() >= 0.6 * lift_steps * cfg_.max_step_m &&
              std::acos(std::clamp(T0.linear().col(2).dot(T1.linear().col(2)), -1.0, 1.0)) <= cfg_.funnel_tilt_rad;
  }
  mj_deleteData(s);
  return grasped;
}

Action ScriptedExpert::act_measured(const mjData* d) {
  const Isometry3d T_meas = site_pose(d, idx_.robot.tcp_site);
  if (!started_) {
    if (!rehearsal_ && cfg_.rehearse_side_grasps &&
        std::abs((object_pose(d) * grasp_.T_object_grasp).linear()(2, 2)) < kSideToolZ)
      plan_side_tilt(d);
    // Where the object frame rests standing on the table (not where it is now: the expert may take
    // over with the object held or knocked about).
    rest_z_ = kTableTopZ - object_bottom_z_;
    started_ = true;
  }
  T_world_tcpCmd_ = T_meas;  // every step is planned from where the robot IS
  const Vector3d p_meas = T_meas.translation();
  const Matrix3d R_meas = T_meas.linear();
  const std::array<bool, 2> pads = pad_contacts(d);
  const bool holding = pads[0] && pads[1];
  untouched_steps_ = pads[0] || pads[1] ? 0 : untouched_steps_ + 1;
  const double opening = gripper_opening(d, idx_.robot);

  const Isometry3d T_world_object = object_pose(d);
  const bool held_up = holding && T_world_object.translation().z() - rest_z_ >= cfg_.min_lifted_m;
  lifted_steps_ = held_up ? lifted_steps_ + 1 : 0;
  if (lifted_steps_ >= cfg_.min_lifted_steps) lifted_enough_ = true;  // the grasp has counted
  const Isometry3d T_world_grasp = T_world_object * grasp_.T_object_grasp;
  const Vector3d approach = T_world_grasp.linear().col(2);
  const bool side = std::abs(approach.z()) < kSideToolZ;
  const Vector3d p_tcp_grasp = T_world_grasp.translation() - grasp_.depth_m * approach;
  const Vector3d p_pre = side ? Vector3d(p_tcp_grasp + cfg_.pregrasp_side_m * (approach + Vector3d::UnitZ()))
                              : Vector3d(p_tcp_grasp + cfg_.pregrasp_m * approach);
  const double z_safe = T_world_object.translation().z() + object_top_z_ +
                        (side ? cfg_.side_clearance_m : cfg_.clearance_m);
  const Vector3d p_transit(p_pre.x(), p_pre.y(), std::max(z_safe, p_pre.z()));
  const bool lost = untouched_steps_ >= cfg_.lost_steps ||
                    (T_world_grasp.translation() - p_meas).norm() > cfg_.lost_m;
  const bool on_table = object_touches_table(d);
  // Off the table and hanging on the gripper (wedged between a finger and a pad, or picked up by
  // whoever drove before): whatever the phase says, the object is carried.
  const bool attached = !on_table && robot_touches_object(d) &&
                        T_world_object.translation().z() - rest_z_ > cfg_.attached_lift_m;
  const bool before_close = phase_ == ExpertPhase::kRise || phase_ == ExpertPhase::kTransit ||
                            phase_ == ExpertPhase::kTurn || phase_ == ExpertPhase::kPregrasp ||
                            phase_ == ExpertPhase::kApproach;
  if (before_close && attached) {  // put it down where it belongs, then see (done)
    R_carry_ = R_meas;
    enter(ExpertPhase::kLower);
  }
  // The funnel (ExpertConfig::funnel): the phase before the grasp follows from where the tcp is.
  bool in_cone = false, above_pre = false;
  if (cfg_.funnel && !attached) {
    const Vector3d along = p_tcp_grasp - p_pre;
    const double length = along.norm();
    const Vector3d u = along / std::max(length, 1e-9);
    const Vector3d rel = p_meas - p_pre;
    const double s = rel.dot(u);  // how far along the approach, from the pre-grasp
    const double lateral = (rel - s * u).norm();
    const double to_go = std::clamp(length - s, 0.0, length);
    const double off_grasp_rad = angle_between(grasp_rotation(T_world_grasp), R_meas);
    in_cone = s >= -cfg_.measured_reached_m && s <= length + cfg_.funnel_deep_m &&
              lateral <= cfg_.off_path_m + cfg_.funnel_slope * to_go && off_grasp_rad <= cfg_.off_path_rad;
    above_pre = !side && p_meas.z() >= p_pre.z() - cfg_.measured_reached_m &&
                p_pre.z() >= T_world_object.translation().z() + object_top_z_ + cfg_.funnel_clear_m;
    // Gripper open before the grasp, or "closing" while whoever drives has not closed: whether to
    // close is judged afresh in every such state.
    const bool open_close = phase_ == ExpertPhase::kClose && opening >= cfg_.open_enough;
    if (before_close || open_close) {
      const bool near = (p_tcp_grasp - p_meas).norm() <= cfg_.funnel_try_m && lateral <= cfg_.funnel_close_lateral_m &&
                        off_grasp_rad <= cfg_.funnel_grasp_rad;
      if (!rehearsal_ && near && opening >= cfg_.open_enough && closing_grasps(d)) {
        if (phase_ != ExpertPhase::kClose) enter(ExpertPhase::kClose);
        p_goal_ = p_meas;  // close here
        R_hold_ = R_meas;
      } else if (in_cone) {
        if (phase_ != ExpertPhase::kApproach) enter(ExpertPhase::kApproach);
      } else if (above_pre || open_close) {  // open_close outside the cone: back out the way in
        if (phase_ != ExpertPhase::kPregrasp) enter(ExpertPhase::kPregrasp);
      }
    }
  }

  Action a{0, 0, 0, 0, 0, 0, gripper_};
  auto at = [&](const Vector3d& p, const Matrix3d& R, double tol_m, double tol_rad) {
    return (p - p_meas).norm() <= tol_m && angle_between(R, R_meas) <= tol_rad;
  };
  auto reached = [&](const Vector3d& p, const Matrix3d& R) {
    return at(p, R, cfg_.measured_reached_m, cfg_.measured_reached_rad);
  };
  auto move = [&](const Vector3d& p, const Matrix3d& R, double step) { move_towards(p, R, step, a); };
  // Turns about the world z axis (top-down transit, side grasps' turn, the carry), which can reach
  // 180 deg: from a measured pose that is a little tilted (noise, another actor), the geodesic to a
  // goal nearly 180 deg away has an ill-conditioned axis, far from vertical, and a step along it
  // tilts the tool (seeds 1022, 1028, 1029 under DART noise: side grasps whose turn tilted the tool
  // up and stalled in transit). Step towards the goal turned back about world z to one step's turn
  // from here, so the axis stays near vertical.
  auto yaw_step_goal = [&](const Matrix3d& R_goal) {
    const Matrix3d R_rel = R_goal * R_meas.transpose();
    const double yaw = std::atan2(R_rel(1, 0), R_rel(0, 0));
    const double step = std::clamp(yaw, -cfg_.max_rot_rad, cfg_.max_rot_rad);
    return Matrix3d(Eigen::AngleAxisd(step - yaw, Vector3d::UnitZ()).toRotationMatrix() * R_goal);
  };
  // Where the object's footprint centre is (see the default mode's carry), for carry and lower.
  auto carry_goal_xy = [&]() {
    const bool upright = T_world_object.linear()(2, 2) > std::cos(kPi / 4);
    const Vector3d p_foot = upright ? Vector3d(T_world_object * Vector3d(p_object_centre_.x(), p_object_centre_.y(), 0.0))
                                    : object_centre_world(d);
    const Vector3d offset = p_foot - p_meas;
    return Vector3d(p_world_place_.x() - offset.x(), p_world_place_.y() - offset.y(), 0.0);
  };

  // Phases that complete in this state hand over to the next within the same act(); the action is
  // the first unfinished phase's. Bounded: a state cannot complete every phase.
  bool acted = false;
  for (int transitions = 0; !acted && transitions < 16; ++transitions) {
    switch (phase_) {
      case ExpertPhase::kRise:
        gripper_ = 1.0;
        if (p_meas.z() >= z_safe - cfg_.measured_reached_m) {
          enter(ExpertPhase::kTransit);
          break;
        }
        move(Vector3d(p_meas.x(), p_meas.y(), z_safe), R_meas, cfg_.max_step_m);
        acted = true;
        break;
      case ExpertPhase::kTransit:
      case ExpertPhase::kTurn: {
        gripper_ = 1.0;
        if (p_meas.z() < z_safe - cfg_.below_transit_m) {  // pushed down: up first
          enter(ExpertPhase::kRise);
          break;
        }
        Matrix3d R = grasp_rotation(T_world_grasp);
        R_grasp_ = R;
        have_R_grasp_ = true;
        Matrix3d R_goal = R;
        ExpertPhase next = ExpertPhase::kPregrasp;
        if (phase_ == ExpertPhase::kTransit && std::abs(R.col(2).z()) < kSideToolZ) {
          // Side grasp: the tilt first (as in the default mode), then phase turn.
          R_goal = side_tilt_goal(&R, std::atan2(p_meas.y(), p_meas.x()), R_meas);
          next = ExpertPhase::kTurn;
        }
        if (reached(p_transit, R_goal)) {
          enter(next);
          break;
        }
        // The side tilt is no turn about z; the top-down transit and the turn are.
        move(p_transit, next == ExpertPhase::kTurn ? R_goal : yaw_step_goal(R_goal), cfg_.max_step_m);
        acted = true;
        break;
      }
      case ExpertPhase::kPregrasp: {
        gripper_ = 1.0;
        R_grasp_ = grasp_rotation(T_world_grasp);
        have_R_grasp_ = true;
        const double off = std::min(distance_to_segment(p_meas, p_transit, p_pre),
                                    distance_to_segment(p_meas, p_pre, p_tcp_grasp));
        if (!above_pre && !in_cone && off > cfg_.pregrasp_off_path_m) {  // far from the way in: start over from above
          enter(ExpertPhase::kRise);
          break;
        }
        const bool open = opening >= cfg_.open_enough;
        if (!open && (p_meas - p_tcp_grasp).norm() < cfg_.open_wait_m) {  // near the part: open first
          a = Action{0, 0, 0, 0, 0, 0, gripper_};
          acted = true;
          break;
        }
        if (open && reached(p_pre, R_grasp_)) {
          enter(ExpertPhase::kApproach);
          break;
        }
        move(p_pre, R_grasp_, cfg_.max_step_m);
        acted = true;
        break;
      }
      case ExpertPhase::kApproach: {
        gripper_ = 1.0;
        R_grasp_ = grasp_rotation(T_world_grasp);
        have_R_grasp_ = true;
        const bool off_path = cfg_.funnel ? !in_cone
                                          : distance_to_segment(p_meas, p_pre, p_tcp_grasp) > cfg_.off_path_m ||
                                                angle_between(R_grasp_, R_meas) > cfg_.off_path_rad;
        if (off_path) {  // pushed off the way in
          enter(ExpertPhase::kPregrasp);
          break;
        }
        if (opening < cfg_.open_enough) {  // closed (by someone else): open in place first
          a = Action{0, 0, 0, 0, 0, 0, gripper_};
          acted = true;
          break;
        }
        if (at(p_tcp_grasp, R_grasp_, cfg_.measured_grasp_m, cfg_.funnel ? cfg_.funnel_grasp_rad : cfg_.measured_grasp_rad) &&
            ++phase_steps_ > cfg_.settle_steps) {
          p_goal_ = p_tcp_grasp;
          R_hold_ = R_grasp_;
          enter(ExpertPhase::kClose);
          break;
        }
        const double dist = (p_tcp_grasp - p_meas).norm();
        move(p_tcp_grasp, R_grasp_, dist < cfg_.slow_zone_m ? cfg_.slow_step_m : cfg_.max_step_m);
        acted = true;
        break;
      }
      case ExpertPhase::kClose:
        if (cfg_.funnel && opening >= cfg_.open_enough) {  // not closed yet (whoever drives did not close)
          gripper_ = 0.0;
          move(p_goal_, R_hold_, cfg_.slow_step_m);
          acted = true;
          break;
        }
        if (phase_steps_ >= cfg_.close_steps && holding) {
          p_goal_ = p_meas + Vector3d(0, 0, cfg_.lift_m);
          R_hold_ = R_meas;
          enter(ExpertPhase::kLift);
          break;
        }
        if (phase_steps_ >= cfg_.max_close_steps && (pads[0] || pads[1]) && !on_table) {
          // One pad and a finger hold it off the table (a grasp knocked askew): lift it as it is
          // (if it falls, lift / carry notice).
          p_goal_ = p_meas + Vector3d(0, 0, cfg_.lift_m);
          R_hold_ = R_meas;
          enter(ExpertPhase::kLift);
          break;
        }
        if (phase_steps_ >= cfg_.max_close_steps || (phase_steps_ >= cfg_.close_steps && !pads[0] && !pads[1])) {
          // Closed on nothing (or not both pads on the part for long): open, back out, try again.
          gripper_ = 1.0;
          enter(ExpertPhase::kPregrasp);
          break;
        }
        gripper_ = 0.0;
        ++phase_steps_;
        move(p_goal_, R_hold_, cfg_.slow_step_m);  // hold the grasp pose
        acted = true;
        break;
      case ExpertPhase::kLift:
        if (lost) {
          recover(d);
          break;
        }
        gripper_ = 0.0;
        // The funnel: whoever drives may carry before the lift is done (a policy lifts on its way
        // to the place point). The lift goes straight up from here, and ends once the object has
        // been held up long enough to count, wherever the tcp is.
        if (cfg_.funnel) p_goal_.head<2>() = p_meas.head<2>();
        if (reached(p_goal_, R_hold_) || (cfg_.funnel && lifted_enough_)) {
          // The carry's turn, as in the default mode (from the measured state).
          const Vector3d c = object_centre_world(d);
          const double lever = (c - p_meas).head<2>().norm();
          double psi = 0;
          if (side || lever > cfg_.long_lever_m)
            psi = std::remainder(std::atan2(p_world_place_.y(), p_world_place_.x()) - std::atan2(c.y(), c.x()),
                                 2 * kPi);
          if (!side) psi = carry_yaw(d, p_meas, psi);
          R_carry_ = Eigen::AngleAxisd(psi, Vector3d::UnitZ()).toRotationMatrix() * R_hold_;
          z_carry_ = p_goal_.z();
          enter(ExpertPhase::kCarry);
          break;
        }
        move(p_goal_, R_hold_, 0.5 * cfg_.max_step_m);
        acted = true;
        break;
      case ExpertPhase::kCarry: {
        if (lost) {
          recover(d);
          break;
        }
        gripper_ = 0.0;
        Vector3d goal = carry_goal_xy();
        goal.z() = z_carry_;
        const double dxy = (goal - p_meas).head<2>().norm();
        if (reached(goal, R_carry_) &&
            (lifted_steps_ >= cfg_.min_lifted_steps || ++phase_steps_ > cfg_.min_lifted_steps)) {
          enter(ExpertPhase::kLower);
          break;
        }
        // The funnel: the footprint over the place point after the grasp has counted is where the
        // lowering starts, whatever the height and the tool's turn whoever drives carried it at
        // (the carry height and turn are the expert's own way there, not a condition of the place).
        if (cfg_.funnel && lifted_enough_ && dxy <= cfg_.place_align_tol_m) {
          R_carry_ = R_meas;
          enter(ExpertPhase::kLower);
          break;
        }
        move(goal, yaw_step_goal(R_carry_), dxy < cfg_.slow_zone_m ? cfg_.slow_step_m : cfg_.max_step_m);
        acted = true;
        break;
      }
      case ExpertPhase::kLower: {
        if (lost && !on_table && !attached) {
          recover(d);
          break;
        }
        gripper_ = 0.0;
        const double bottom_z = T_world_object.translation().z() + object_bottom_z_;
        const double above = bottom_z - (kTableTopZ + cfg_.place_clearance_m);
        Vector3d goal = carry_goal_xy();
        const double off_point = (goal - p_meas).head<2>().norm();
        if ((on_table || above <= 1e-3) && off_point > cfg_.place_retry_m) {
          // Touched down off the point (pushed on the way down): up a little, over it, down again.
          goal.z() = p_meas.z() + cfg_.slow_step_m;
          move(goal, R_carry_, cfg_.slow_step_m);
          acted = true;
          break;
        }
        if (on_table || above <= 1e-3) {
          p_goal_ = p_meas;
          R_hold_ = R_meas;
          enter(ExpertPhase::kRelease);
          break;
        }
        // Near the table, put the footprint over the point before going on down (noise or another
        // actor may have pushed it off; once it touches down it stays where it landed).
        const bool over_point = (goal - p_meas).head<2>().norm() <= cfg_.place_align_tol_m;
        goal.z() = above > cfg_.place_align_m || over_point ? p_meas.z() - above : p_meas.z();
        move(goal, R_carry_, above < cfg_.slow_zone_m ? cfg_.slow_step_m : cfg_.max_step_m);
        acted = true;
        break;
      }
      case ExpertPhase::kRelease:
        gripper_ = 1.0;
        if ((phase_steps_ >= cfg_.open_steps && !pads[0] && !pads[1]) || phase_steps_ >= cfg_.open_steps + 10) {
          // Back out the way the gripper came (from the pose it released at).
          p_goal_ = side ? Vector3d(p_goal_ + cfg_.pregrasp_side_m * (Vector3d::UnitZ() - R_hold_.col(2)))
                         : Vector3d(p_goal_ - cfg_.retreat_m * R_hold_.col(2));
          enter(ExpertPhase::kRetreat);
          break;
        }
        ++phase_steps_;
        move(p_goal_, R_hold_, cfg_.slow_step_m);
        acted = true;
        break;
      case ExpertPhase::kRetreat:
        gripper_ = 1.0;
        if (reached(p_goal_, R_hold_)) {
          p_goal_ += Vector3d(0, 0, cfg_.retreat_up_m);
          enter(ExpertPhase::kRetreatUp);
          break;
        }
        move(p_goal_, R_hold_, 0.5 * cfg_.max_step_m);
        acted = true;
        break;
      case ExpertPhase::kRetreatUp:
        gripper_ = 1.0;
        if (reached(p_goal_, R_hold_)) {
          enter(ExpertPhase::kDone);
          break;
        }
        move(p_goal_, R_hold_, cfg_.max_step_m);
        acted = true;
        break;
      case ExpertPhase::kDone: {
        // Not resting at the place point (released elsewhere, knocked over, carried off): again.
        const bool upright = T_world_object.linear()(2, 2) > std::cos(kPi / 4);
        const Vector3d p_foot = T_world_object * Vector3d(p_object_centre_.x(), p_object_centre_.y(), 0.0);
        if (on_table && upright && (p_foot - p_world_place_).head<2>().norm() > cfg_.misplaced_m) {
          recover(d);
          break;
        }
        gripper_ = 1.0;
        a = Action{0, 0, 0, 0, 0, 0, gripper_};
        acted = true;
        break;
      }
    }
  }
  a[6] = gripper_;
  ++steps_;
  return a;
}

}  // namespace spacevla::sim_backend
