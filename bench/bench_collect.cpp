// `collect` throughput: N expert episodes (default 200, the target: <= 15 min on 2 cores)
// written in the paper's layout by `workers` threads, against a baseline measured in the same run:
// the same kind of episodes simulated by one thread with nothing marked or written (Simulator +
// expert only). Reports episodes/min and the ratio of collect's per-episode core time to the bare
// simulation's, i.e. what marking (anchor server over gRPC), PNG and JSON writing and threading add.
//
//   bench_collect [episodes=200] [workers=2] [baseline_episodes=10] [out_dir=/tmp/spacevla_bench_collect]
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "collect.hpp"
#include "spacevla/loop/episode_runner.hpp"

namespace ex = spacevla::experiments;
namespace sb = spacevla::sim_backend;

int main(int argc, char** argv) {
  const int episodes = argc > 1 ? std::max(1, std::atoi(argv[1])) : 200;
  const int workers = argc > 2 ? std::max(1, std::atoi(argv[2])) : 2;
  const int baseline_episodes = argc > 3 ? std::max(1, std::atoi(argv[3])) : 10;
  const std::string out_dir = argc > 4 ? argv[4] : "/tmp/spacevla_bench_collect";

  // Baseline: the first episodes' simulation alone, one thread.
  ex::CollectOptions options;
  options.assets_dir = SPACEVLA_ASSETS_DIR;
  options.out_dir = out_dir;
  options.episodes = episodes;
  options.workers = workers;
  options.progress = true;
  sb::SimOptions sim_options;
  sim_options.assets_dir = SPACEVLA_ASSETS_DIR;
  sb::Simulator sim(sim_options);
  sb::ExpertConfig expert;
  expert.max_step_m = options.expert_step_m;
  long baseline_steps = 0;
  const auto b0 = std::chrono::steady_clock::now();
  for (int i = 0; i < baseline_episodes; ++i) {
    sb::EpisodeConfig config;
    config.seed = ex::episode_seed(options.seed, i, 0);
    config.width = options.width;
    config.height = options.height;
    spacevla::loop::ExpertSource source(expert);
    spacevla::loop::RunOptions run;
    run.max_steps = options.max_steps;
    baseline_steps += spacevla::loop::EpisodeRunner(sim, nullptr).run(config, source, run).steps;
  }
  const double baseline_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - b0).count();

  std::filesystem::remove_all(out_dir);
  const ex::CollectSummary s = ex::run_collect(options);
  std::filesystem::remove_all(out_dir);

  const double baseline_per_episode_s = baseline_s / baseline_episodes;
  const double collect_core_s_per_episode = s.wall_s * workers / s.collected;
  nlohmann::json out = {
      {"benchmark", "collect"},
      {"episodes", s.collected},
      {"workers", workers},
      {"image", {options.width, options.height}},
      {"wall_s", s.wall_s},
      {"episodes_per_min", 60.0 * s.collected / s.wall_s},
      {"frames", s.frames},
      {"frames_per_episode", static_cast<double>(s.frames) / s.collected},
      {"attempts", s.attempts},
      {"first_attempt_expert_success", s.first_attempt_successes},
      {"baseline_sim_only", {{"episodes", baseline_episodes},
                             {"s_per_episode", baseline_per_episode_s},
                             {"control_steps_per_s", baseline_steps / baseline_s}}},
      {"ratio_collect_core_s_per_episode_vs_sim_only", collect_core_s_per_episode / baseline_per_episode_s},
      {"target_wall_s_for_200", 900},
      {"projected_wall_s_for_200", s.wall_s * 200.0 / s.collected}};
  std::cout << out.dump(2) << std::endl;
  return 0;
}
