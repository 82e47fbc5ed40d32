// The UR3 + parallel-gripper MuJoCo model (assets/robots/ur3.xml, ur3_robot.xml) and the UR3 DH
// forward kinematics it is checked against.
//
// Frames (docs/DESIGN.md section 4): metres, radians, z up, robot base at the world origin. A pose named
// T_a_b maps points in frame b to frame a.
//
// DH <-> MuJoCo convention. Standard DH, T_{i-1,i} = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i), with the
// UR3 (CB3) numbers below and zero joint offsets. In the MJCF, body k is DH frame k-1 rotated by q_k
// about its z axis, so arm qpos == DH joint angles and the `flange` site is the DH flange frame (z out
// of the tool flange). The constant between them, kT_flangeDh_flangeSite, is therefore the identity;
// it is the one place to change if the MJCF's flange site is ever re-oriented.
//
// Gripper: ONE control value in [0 = closed, 1 = open] (OpenVLA's convention) drives the gap between
// the pads' inner faces to width = kGripperMaxWidth * ctrl (see ur3_robot.xml for the actuator).
#pragma once

#include <Eigen/Geometry>
#include <mujoco/mujoco.h>

#include <array>
#include <memory>
#include <stdexcept>
#include <string>

namespace spacevla::sim_backend {

using JointVector = std::array<double, 6>;

// --- UR3 (CB3) standard DH parameters (docs/DESIGN.md section 8) ---------------------------------------
inline constexpr double kPi = 3.14159265358979323846;
inline constexpr JointVector kUr3DhD = {0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819};
inline constexpr JointVector kUr3DhA = {0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0};
inline constexpr JointVector kUr3DhAlpha = {kPi / 2, 0.0, 0.0, kPi / 2, -kPi / 2, 0.0};

// Joint limits (all six: +-2 pi), rated torques (Nm) and speeds (rad/s).
inline constexpr double kUr3JointLimit = 2 * kPi;
inline constexpr JointVector kUr3MaxTorque = {56, 56, 28, 12, 12, 12};
inline constexpr JointVector kUr3MaxSpeed = {kPi, kPi, kPi, 2 * kPi, 2 * kPi, 2 * kPi};

// A convenient upright pose (elbow up, tool pointing down).
inline constexpr JointVector kUr3HomeQ = {0.0, -kPi / 2, kPi / 2, -kPi / 2, -kPi / 2, 0.0};

// T_{i-1,i}(q) of one DH row (i = 0..5 for joints 1..6).
Eigen::Isometry3d ur3_dh_link(int i, double q);
// T_base_flange(q): the UR3 DH forward kinematics. The base frame is the world frame of the MJCF.
Eigen::Isometry3d ur3_dh_fk(const JointVector& q);

// The constant T_flangeDh_flangeSite between the DH flange frame and MuJoCo's `flange` site frame.
// Identity by construction of the MJCF (see the header comment). The only place it is defined.
const Eigen::Isometry3d& kT_flangeDh_flangeSite();

// --- Names in the MJCF ------------------------------------------------------------------------------
inline constexpr std::array<const char*, 6> kArmJointNames = {
    "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
    "wrist_1_joint",      "wrist_2_joint",       "wrist_3_joint"};
inline constexpr std::array<const char*, 6> kArmActuatorNames = {
    "shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"};
inline constexpr const char* kFingerLeftJoint = "finger_left_joint";
inline constexpr const char* kFingerRightJoint = "finger_right_joint";
inline constexpr const char* kGripperActuator = "gripper";
inline constexpr const char* kFlangeSite = "flange";
inline constexpr const char* kTcpSite = "tcp";
inline constexpr const char* kPadLeftGeom = "pad_left";
inline constexpr const char* kPadRightGeom = "pad_right";

// Gripper mapping: width (gap between the pads' inner faces, m) = kGripperMaxWidth * ctrl.
inline constexpr double kGripperMaxWidth = 0.085;
// Half-thickness of each pad box along the closing direction (flange y), as in ur3_robot.xml.
inline constexpr double kPadHalfThickness = 0.004;
// Clamps ctrl to [0, 1] and returns the commanded width.
double gripper_width_from_ctrl(double ctrl);
// Inverse of the above, clamped to [0, 1].
double gripper_ctrl_from_width(double width);

// Default model path: <SPACEVLA_ASSETS_DIR>/robots/ur3.xml.
std::string default_ur3_path();

// --- Loading ------------------------------------------------------------------------------------------
class MjcfLoadError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct MjModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
struct MjDataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};
using MjModelPtr = std::unique_ptr<mjModel, MjModelDeleter>;
using MjDataPtr = std::unique_ptr<mjData, MjDataDeleter>;

// mj_loadXML; on failure throws MjcfLoadError "cannot load MJCF '<path>': <MuJoCo's error text>".
MjModelPtr load_mjcf(const std::string& path);

// Ids and addresses of the UR3's parts in any model that contains ur3_robot.xml (the stand-alone
// robot or a scene). find() throws std::runtime_error naming the first missing element.
struct Ur3Indices {
  std::array<int, 6> arm_joint{};     // joint ids
  std::array<int, 6> arm_qpos{};      // qpos addresses
  std::array<int, 6> arm_dof{};       // qvel / dof addresses
  std::array<int, 6> arm_actuator{};  // actuator ids (ctrl indices)
  std::array<int, 2> finger_joint{};  // left, right
  std::array<int, 2> finger_qpos{};
  int gripper_actuator = -1;
  int flange_site = -1;
  int tcp_site = -1;
  std::array<int, 2> pad_geom{};  // left, right

  static Ur3Indices find(const mjModel* m);
};

// T_world_site from site_xpos / site_xmat (needs mj_kinematics or mj_forward first).
Eigen::Isometry3d site_pose(const mjData* d, int site_id);
// T_world_geom from geom_xpos / geom_xmat.
Eigen::Isometry3d geom_pose(const mjData* d, int geom_id);
// The gripper's measured opening in [0 closed, 1 open]: the pads' centre distance less their two
// half-thicknesses, over kGripperMaxWidth, clamped (what SimObservation::gripper_opening reports and
// the scripted expert reads).
double gripper_opening(const mjData* d, const Ur3Indices& idx);

// Owns a loaded model and one mjData, with the UR3's indices.
class Ur3Model {
 public:
  explicit Ur3Model(const std::string& path = default_ur3_path());

  const mjModel* model() const { return model_.get(); }
  mjModel* model() { return model_.get(); }
  const mjData* data() const { return data_.get(); }
  mjData* data() { return data_.get(); }
  const Ur3Indices& indices() const { return idx_; }

  JointVector arm_qpos() const;
  void set_arm_qpos(const JointVector& q);  // writes qpos only; call kinematics()/forward()
  void set_arm_ctrl(const JointVector& q_target);
  void set_gripper_ctrl(double ctrl);  // clamped to [0, 1]

  void kinematics();  // mj_kinematics
  void forward();     // mj_forward
  void step(int n = 1);

  Eigen::Isometry3d flange_pose() const;  // T_world_flange (MuJoCo site)
  Eigen::Isometry3d tcp_pose() const;     // T_world_tcp
  // Gap between the pads' inner faces, measured from the pad geoms' poses (m).
  double pad_gap() const;

 private:
  MjModelPtr model_;
  MjDataPtr data_;
  Ur3Indices idx_;
};

}  // namespace spacevla::sim_backend
