// Action statistics in OpenVLA's dataset_statistics.json layout (docs/DESIGN.md §6):
//   {name: {action: {mean, std, min, max, q01, q99, mask}, num_transitions, num_trajectories}}
// mean/std per dimension (population std), q01/q99 the 1st/99th percentiles with linear
// interpolation between order statistics (numpy's default), mask true for the dimensions OpenVLA
// normalises (the six pose deltas) and false for the gripper, which stays in [0 closed, 1 open].
#pragma once

#include <array>
#include <string>
#include <vector>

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

nlohmann::json to_json(const ActionStatistics& stats);  // the {action, num_transitions, num_trajectories} object

}  // namespace spacevla::experiments
