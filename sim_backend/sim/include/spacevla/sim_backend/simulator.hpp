// Simulator: one tabletop episode at a time — the MuJoCo scene (tabletop.hpp), the Cartesian
// controller (cartesian_controller.hpp), headless rendering (renderer.hpp) and the task monitor
// (task_monitor.hpp) behind reset / step / observation. The gRPC SimService is a thin adapter over it.
//
// Episodes are deterministic per seed: the seed picks (unless given) the object, the grasp affordance,
// the object's planar pose in kReachRegion (side affordances turned to a reachable yaw), the place
// spot on the table, and the camera path's randomness.
//
// Anchors of an episode: the grasp anchor is the chosen affordance's point on the object (object
// frame, radius grasp_radius_m); the place anchor is the place spot on the table top (world frame,
// radius place_radius_m), where the object's centre should end.
//
// Cameras (each observation carries the camera model in the projection library's convention):
//   static   the scene's fixed "front" camera, mounted as a cell would mount it: on a post beside the
//            robot's base at the table's -y side, 0.8 m up, looking down ~48 deg across the reach
//            region (tabletop.hpp). Side grasps face back towards the robot (reachable_yaw), so a camera
//            across the table from the robot sees them from behind their object, and one behind the
//            robot sees the gripper's back cover them all the approach long; from the side it sees
//            most of them directly, the gripper coming in across its view;
//   orbit    a camera on a curved rail around that side: it swings along an arc of the circle
//            through the front camera's azimuth (orbit_radius_m out, orbit_height_m up, centred on
//            the reach region), +-orbit_half_arc_rad, there and back once per orbit_period_s,
//            starting at the front camera's azimuth;
//   jitter   the front camera shaken by seeded hand-held noise (a few mm, a fraction of a degree);
//   scripted EpisodeConfig::camera_path: one eye + target point per control step (metres, world
//            frame), the last one held.
#pragma once

#include <array>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "spacevla/projection/camera.hpp"
#include "spacevla/sim_backend/cartesian_controller.hpp"
#include "spacevla/sim_backend/renderer.hpp"
#include "spacevla/sim_backend/tabletop.hpp"
#include "spacevla/sim_backend/task_monitor.hpp"

namespace spacevla::sim_backend {

// Where episodes start: kTabletopReadyQ raised 12 cm with the tool still pointing down, so the open
// gripper clears even a thermos (0.25 m tall) standing right under it. Computed once with the
// Cartesian controller on the stand-alone robot (assets/robots/ur3.xml).
const JointVector& tabletop_start_q(const std::string& assets_dir = default_assets_dir());

enum class CameraMotion { kStatic, kOrbit, kJitter, kScripted };
// "static" | "orbit" | "jitter" | "scripted"; throws std::invalid_argument naming the accepted ones.
CameraMotion parse_camera_motion(const std::string& name);

// The task's time limit (TaskRules::time_limit_s, simulated seconds) for a budget of control steps:
// what a --max-steps option must set, or the monitor's default 30 s ends the episode at 300 steps.
inline double time_limit_for_steps(int steps) { return steps * CartesianControllerConfig{}.control_period_s; }

struct SimOptions {
  std::string assets_dir = default_assets_dir();
  std::string gl_backend = "auto";
  bool shadows = false;          // shadows cost several times the frame (renderer.hpp)
  // Offscreen MSAA samples. 0: on Mesa's llvmpipe 4x (MuJoCo's default) costs 2.4x the 224x224 frame
  // (7.5 vs 3.1 ms, bench_sim), the difference between ~40 and ~60 control steps/s; edges alias by
  // up to a pixel. -1: the model's default.
  int multisamples = 0;
  double grasp_radius_m = 0.02;
  double place_radius_m = 0.03;
  // The orbiting camera (see the notes at the top): on a circle orbit_radius_m out from the reach
  // region's centre, orbit_height_m above it, swinging orbit_half_arc_rad either side of the
  // front camera's azimuth, one swing there and back per orbit_period_s.
  double orbit_radius_m = 0.67;
  double orbit_height_m = 0.75;
  double orbit_period_s = 20.0;
  double orbit_half_arc_rad = 0.785;  // 45 deg: from diagonally behind the robot to diagonally in front
  double fovy_deg = 45.0;
  TaskRules rules;
};

struct CameraPathPoint {
  Eigen::Vector3d eye_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d target_world = Eigen::Vector3d::UnitX();
};
inline constexpr size_t kMaxCameraPathPoints = 100000;

struct EpisodeConfig {
  uint64_t seed = 0;
  std::string object;            // empty: chosen by the seed
  std::string affordance;        // empty: chosen by the seed
  CameraMotion camera_motion = CameraMotion::kStatic;
  // kScripted only: step i uses point min(i, size - 1). Sent inline (the simulator opens no file
  // a remote client names); reset() checks it (1 to kMaxCameraPathPoints finite points, eye and
  // target at least 1 mm apart).
  std::vector<CameraPathPoint> camera_path;
  int width = 224;
  int height = 224;
  bool want_depth = false;
  bool want_segmentation = false;
};

struct SimObservation {
  Frame frame;                               // rgb (and depth / segmentation on request)
  projection::Camera camera;                 // intrinsics + T_world_cam of this frame
  Eigen::Isometry3d T_world_object = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_world_tcp = Eigen::Isometry3d::Identity();
  JointVector joint_positions_rad{};
  double gripper_opening = 1;                // [0 closed, 1 open], measured from the pad gap
  TaskEvents events;
  double time_s = 0;
  int step_index = 0;
};

// What the episode is about; fixed at reset.
struct EpisodeInfo {
  uint64_t seed = 0;
  std::string object;
  std::string affordance;
  TabletopSpec spec;
  TaskAnchors anchors;                       // grasp anchor (object frame) and place anchor (world)
  Eigen::Isometry3d T_object_grasp = Eigen::Isometry3d::Identity();  // grasp site: z = approach
};

// The episode a config describes, without building it: deterministic per seed (object, affordance,
// object pose — yaw from reachable_yaw() for side grasps and far-out points, else uniform, redrawn
// while a footprint would leave the table — place spot at least 15 cm from the object). Throws
// std::invalid_argument for an unknown object or affordance. Simulator::reset() uses it; so can
// anything that wants the same episode distribution without rendering (the expert's test).
EpisodeInfo plan_episode(const EpisodeConfig& config, const SimOptions& options = {});

class Simulator {
 public:
  explicit Simulator(SimOptions options = {});
  ~Simulator();
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;

  // Starts a new episode. Throws std::invalid_argument for an unknown object / affordance / camera
  // file or a bad image size (the previous episode, if any, is then left as it was).
  const SimObservation& reset(const EpisodeConfig& config);
  // Executes one 7-DoF action (cartesian_controller.hpp) and renders the next observation. Throws
  // std::invalid_argument for a bad action (the episode is left intact), std::logic_error before
  // the first reset.
  const SimObservation& step(const double* action, size_t n);
  const SimObservation& step(const std::array<double, 7>& action) { return step(action.data(), action.size()); }

  const SimObservation& observation() const { return observation_; }
  // What the controller did with the last step's action (clamping, IK error, re-anchoring).
  const StepResult& last_step() const { return last_step_; }
  const CartesianController& controller() const { return *controller_; }  // valid after reset
  const EpisodeInfo& episode() const { return episode_; }
  bool has_episode() const { return data_ != nullptr; }
  const mjModel* model() const { return model_.get(); }
  const mjData* data() const { return data_.get(); }
  const TabletopIndices& indices() const { return indices_; }
  const SimOptions& options() const { return options_; }

 private:
  void observe();
  projection::Isometry3d camera_pose(int step_index);

  SimOptions options_;
  EpisodeConfig config_;
  EpisodeInfo episode_;
  MjModelPtr model_;
  MjDataPtr data_;
  TabletopIndices indices_;
  std::unique_ptr<CartesianController> controller_;
  std::unique_ptr<Renderer> renderer_;
  TaskMonitor monitor_;
  SimObservation observation_;
  StepResult last_step_;
  std::mt19937_64 camera_rng_;
  Eigen::Matrix<double, 6, 1> jitter_offset_ = Eigen::Matrix<double, 6, 1>::Zero();  // x y z, roll pitch yaw
  std::vector<CameraPathPoint> camera_path_;  // scripted: per step
  double rest_z_m_ = 0;
};

}  // namespace spacevla::sim_backend
