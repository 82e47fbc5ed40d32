// Action and proprio statistics in OpenVLA's dataset_statistics.json layout (docs/DESIGN.md §6):
//   {name: {action: {mean, std, min, max, q01, q99, mask}, proprio: {mean, std, min, max, q01, q99},
//           num_transitions, num_trajectories}}
// proprio is the robot state each action was taken from: [x y z roll pitch yaw gripper_opening], the
// tcp position (world, m), its orientation as extrinsic world roll-pitch-yaw (R = Rz Ry Rx, the
// action's convention) with roll in [0, 2 pi) (the tool points down at roll ~ pi, where the usual
// (-pi, pi] would flip sign from frame to frame), and the measured pad opening [0 closed, 1 open].
// mean/std per dimension (population std), q01/q99 the 1st/99th percentiles with linear
// interpolation between order statistics (numpy's default), mask true for the dimensions OpenVLA
// normalises (the six pose deltas) and false for the gripper, which stays in [0 closed, 1 open].
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

namespace spacevla::experiments {

constexpr int kActionDims = 7;
using ActionRow = std::array<double, kActionDims>;

struct ActionStatistics {
  ActionRow mean{}, std{}, min{}, max{}, q01{}, q99{};
  std::array<bool, kActionDims> mask{true, true, true, true, true, true, false};
  size_t num_transitions = 0;
  size_t num_trajectories = 0;
};

// p in [0, 1]; `sorted` ascending and non-empty.
double quantile_sorted(const std::vector<double>& sorted, double p);

// Throws std::invalid_argument when `actions` is empty.
ActionStatistics compute_action_statistics(const std::vector<ActionRow>& actions, size_t num_trajectories);

// The {action, proprio, num_transitions, num_trajectories} object (counts from `action`).
nlohmann::json to_json(const ActionStatistics& action, const ActionStatistics& proprio);

using ProprioRow = ActionRow;  // [x y z roll pitch yaw gripper_opening]
ProprioRow proprio_row(const Eigen::Isometry3d& T_world_tcp, double gripper_opening);

// Per dimension, the fraction of rows strictly outside [q01, q99] of `stats` (what OpenVLA's
// BOUNDS_Q99 normalisation clips).
ActionRow fraction_outside_q01_q99(const std::vector<ActionRow>& rows, const ActionStatistics& stats);

}  // namespace spacevla::experiments
