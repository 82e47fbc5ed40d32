// What a policy sees at one control step (docs/DESIGN.md §4 for frames, units and image layout).
// MuJoCo-free: the episode runner fills it from the simulator's (or a real robot's) observation and the
// anchor server's composited frame; the policy service fills it from a PredictRequest.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

namespace spacevla::policy {

// Task stage (paper §3.1): before the grasp both anchors are drawn; once the grasp is done only the
// place anchor is.
enum class TaskStage { kPreGrasp, kPostGrasp };
const char* to_string(TaskStage stage);  // "PRE_GRASP" / "POST_GRASP"

// The robot's measured state.
struct RobotState {
  Eigen::Isometry3d T_world_tcp = Eigen::Isometry3d::Identity();  // tool centre point in the world
  double gripper_opening = 1.0;                                   // [0 closed, 1 open]
  std::vector<double> joint_positions_rad;                        // optional; base to wrist 3
};

struct PolicyInput {
  cv::Mat3b rgb_marked;            // RGB8 (R G B order), row-major, top-left origin, anchors composited in
  cv::Mat1f depth_m;               // optional (empty = none): metres along the optical axis, 0 unknown,
                                   // the same size as rgb_marked
  std::optional<RobotState> robot; // optional measured state (image-only policies ignore it)
  std::string instruction;         // natural language, non-empty
  TaskStage stage = TaskStage::kPreGrasp;
  std::string unnorm_key;          // dataset statistics key for un-normalising (empty: the policy's default)
  // Episode identity for stateful policies (temporal ensembling of action chunks): the episode's id
  // (empty: every call is a fresh episode) and the control step within it (0 right after the reset).
  // A new id or step_index 0 starts a new episode.
  std::string episode_id;
  int step_index = 0;
};

inline constexpr std::size_t kMaxEpisodeIdBytes = 128;

}  // namespace spacevla::policy
