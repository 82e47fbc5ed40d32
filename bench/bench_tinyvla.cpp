// tinyvla's cost on this machine: training samples/s and the minutes one epoch of a paper-sized
// dataset (120 demonstrations, ~16.6 k frames) takes at each input size, and one step's inference
// against the loop's 100 ms budget at 10 Hz. Baseline in the same run: the 96² network the first
// outside probe used (docs/DESIGN.md §8); ratios are what to compare across machines. The last row is
// the shipped configurations: 128² plus the 64² TCP-centred fovea of the 224² frame, and the same with
// the 64² grasp-mark window (model.hpp); the inference rows include finding the mark's green pixels.
//
//   bench_tinyvla [train_steps] [threads]    (default 20 steps of batch 64, 2 threads)
#include <chrono>
#include <iostream>
#include <utility>
#include <vector>
#include <nlohmann/json.hpp>

#include "spacevla/tinyvla/checkpoint.hpp"
#include "spacevla/tinyvla/model.hpp"
#include "spacevla/tinyvla/tinyvla_policy.hpp"
#include "tinyvla_bench_inputs.hpp"

using namespace spacevla::tinyvla;
using Clock = std::chrono::steady_clock;

namespace {

constexpr int kPaperFrames = 16628;  // the 120-episode training split of the 200-episode static dataset

double train_samples_per_s(const TinyVlaConfig& config, int steps, int batch) {
  TinyVlaNet net(config);
  torch::optim::AdamW opt(net->parameters(), torch::optim::AdamWOptions(1e-3));
  auto images = torch::rand({batch, 3, config.image_size, config.image_size});
  auto fovea = config.fovea_size > 0 ? torch::rand({batch, 3, config.fovea_size, config.fovea_size}) : torch::Tensor();
  const int M = config.mark_window_size;
  auto mark = M > 0 ? torch::rand({batch, 3, M, M}) : torch::Tensor();
  auto proprio = torch::randn({batch, kProprioDims});
  auto words = torch::randint(2, config.vocab_size, {batch, 32}, torch::kInt64);
  auto targets = gaussian_bin_targets(torch::rand({batch, config.chunk, kActionDims}) * 2 - 1, 1.5);
  auto step = [&] {
    auto logits = net->forward(images, torch::Tensor(), fovea, mark, proprio, words, nullptr, nullptr);
    auto loss = -(targets * torch::log_softmax(logits, -1)).sum(-1).mean();
    opt.zero_grad();
    loss.backward();
    opt.step();
  };
  for (int i = 0; i < 3; ++i) step();  // warm-up
  const auto t0 = Clock::now();
  for (int i = 0; i < steps; ++i) step();
  return double(steps) * batch / std::chrono::duration<double>(Clock::now() - t0).count();
}

double inference_ms(const TinyVlaConfig& config, int iterations) {
  Checkpoint ck;
  ck.config = config;
  ck.vocab.add("pick up the object by the green region and place it on the blue region");
  ck.config.vocab_size = ck.vocab.size();
  ck.unnorm_key = "bench";
  ck.statistics_json = spacevla::bench::unit_action_statistics_json("bench");
  for (auto& s : ck.proprio.std) s = 1;
  ck.net = TinyVlaNet(ck.config);
  TinyVlaPolicyOptions po;
  po.threads = 0;  // keep the process's setting
  TinyVlaPolicy policy(std::move(ck), po);
  spacevla::policy::PolicyInput in;
  in.rgb_marked = cv::Mat3b(224, 224, cv::Vec3b(120, 90, 60));
  in.instruction = "Pick up the object by the green region and place it on the blue region.";
  in.robot = spacevla::policy::RobotState{};
  in.episode_id = "bench";
  for (int i = 0; i < 5; ++i) {
    in.step_index = i;
    policy.predict(in);
  }
  const auto t0 = Clock::now();
  for (int i = 0; i < iterations; ++i) {
    in.step_index = 5 + i;
    policy.predict(in);
  }
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count() / iterations;
}

}  // namespace

int main(int argc, char** argv) {
  const int steps = argc > 1 ? std::max(3, std::atoi(argv[1])) : 20;
  const int threads = argc > 2 ? std::max(1, std::atoi(argv[2])) : 2;
  torch::set_num_threads(threads);
  torch::manual_seed(0);
  nlohmann::json rows = nlohmann::json::array();
  double baseline = 0;
  // 224: the native frame (the finer view docs/DESIGN.md §3 asked for); {128, 64}: with the fovea;
  // {128, 64, 64}: and the mark window.
  struct Row {
    int size, fovea, mark;
  };
  const std::vector<Row> configs{{96, 0, 0}, {128, 0, 0}, {224, 0, 0}, {128, 64, 0}, {128, 64, 64}};
  for (const auto& [size, fovea, mark] : configs) {
    TinyVlaConfig c;
    c.image_size = size;
    c.vocab_size = 20;
    if (fovea > 0) {
      c.fovea_size = fovea;
      c.fovea_camera = spacevla::bench::static_camera();
    }
    c.mark_window_size = mark;
    const double sps = train_samples_per_s(c, steps, 64);
    if (size == 96) baseline = sps;
    const double ms = inference_ms(c, 50);
    rows.push_back({{"image_size", size},
                    {"fovea_size", fovea},
                    {"mark_window_size", mark},
                    {"train_samples_per_s", sps},
                    {"minutes_per_epoch_120_demos", kPaperFrames / sps / 60.0},
                    {"ratio_samples_per_s_vs_96", baseline > 0 ? sps / baseline : 1.0},
                    {"inference_ms_per_step", ms},
                    {"fraction_of_10hz_budget", ms / 100.0}});
  }
  std::cout << nlohmann::json{{"bench", "bench_tinyvla"}, {"threads", threads}, {"batch", 64},
                              {"train_steps", steps}, {"rows", rows}}
                   .dump(1)
            << std::endl;
}
