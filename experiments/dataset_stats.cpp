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

nlohmann::json to_json(const ActionStatistics& s) {
  return {{"action",
           {{"mean", s.mean}, {"std", s.std}, {"min", s.min}, {"max", s.max}, {"q01", s.q01}, {"q99", s.q99},
            {"mask", s.mask}}},
          {"num_transitions", s.num_transitions},
          {"num_trajectories", s.num_trajectories}};
}

}  // namespace spacevla::experiments
