#include "dataset_stats.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace spacevla::experiments {

double quantile_sorted(const std::vector<double>& sorted, double p) {
  const double position = p * static_cast<double>(sorted.size() - 1);
  const size_t below = static_cast<size_t>(std::floor(position));
  const size_t above = std::min(below + 1, sorted.size() - 1);
  const double w = position - static_cast<double>(below);
  return sorted[below] + w * (sorted[above] - sorted[below]);
}

ActionStatistics compute_action_statistics(const std::vector<ActionRow>& actions, size_t num_trajectories) {
  if (actions.empty()) throw std::invalid_argument("action statistics: no transitions (is the training split empty?)");
  ActionStatistics s;
  s.num_transitions = actions.size();
  s.num_trajectories = num_trajectories;
  const double n = static_cast<double>(actions.size());
  std::vector<double> column(actions.size());
  for (int k = 0; k < kActionDims; ++k) {
    double sum = 0;
    for (size_t i = 0; i < actions.size(); ++i) sum += column[i] = actions[i][k];
    s.mean[k] = sum / n;
    double sq = 0;
    for (double v : column) sq += (v - s.mean[k]) * (v - s.mean[k]);
    s.std[k] = std::sqrt(sq / n);
    std::sort(column.begin(), column.end());
    s.min[k] = column.front();
    s.max[k] = column.back();
    s.q01[k] = quantile_sorted(column, 0.01);
    s.q99[k] = quantile_sorted(column, 0.99);
  }
  return s;
}

nlohmann::json to_json(const ActionStatistics& a, const ActionStatistics& p) {
  return {{"action",
           {{"mean", a.mean}, {"std", a.std}, {"min", a.min}, {"max", a.max}, {"q01", a.q01}, {"q99", a.q99},
            {"mask", a.mask}}},
          {"proprio", {{"mean", p.mean}, {"std", p.std}, {"min", p.min}, {"max", p.max}, {"q01", p.q01}, {"q99", p.q99}}},
          {"num_transitions", a.num_transitions},
          {"num_trajectories", a.num_trajectories}};
}

ProprioRow proprio_row(const Eigen::Isometry3d& T_world_tcp, double gripper_opening) {
  const Eigen::Matrix3d R = T_world_tcp.linear();
  const Eigen::Vector3d p = T_world_tcp.translation();
  double roll = std::atan2(R(2, 1), R(2, 2));
  if (roll < 0) roll += 2 * M_PI;
  const double pitch = std::asin(std::clamp(-R(2, 0), -1.0, 1.0));
  const double yaw = std::atan2(R(1, 0), R(0, 0));
  return {p.x(), p.y(), p.z(), roll, pitch, yaw, gripper_opening};
}

ActionRow fraction_outside_q01_q99(const std::vector<ActionRow>& rows, const ActionStatistics& stats) {
  ActionRow fraction{};
  if (rows.empty()) return fraction;
  for (const ActionRow& r : rows)
    for (int k = 0; k < kActionDims; ++k) fraction[k] += (r[k] < stats.q01[k] || r[k] > stats.q99[k]) ? 1.0 : 0.0;
  for (double& f : fraction) f /= static_cast<double>(rows.size());
  return fraction;
}

}  // namespace spacevla::experiments
