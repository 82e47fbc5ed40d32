// The trainer's step as `spacevla train` runs it (batch assembly, augmentation, the mixture head's
// cross-entropy, the keypoint losses, AdamW), on the shipped network (128² + the 64² fovea) and a
// synthetic in-memory dataset, under glibc's default heap and with keep_freed_memory_for_reuse()
// (training_memory.hpp), the setting `spacevla train` makes. The setting is process-wide and cannot
// be undone, so each measurement is a child process (this program, re-run with --child), alternated
// defaults / reuse `rounds` times; the baseline is the defaults in the same run. Per child: the
// second epoch's samples/s (the first warms up), and that epoch's minor page faults and kernel CPU
// seconds per step (getrusage), which say where the difference goes.
//
//   bench_trainer [steps_per_epoch] [rounds]    (default 12 steps of batch 64, 2 rounds, 2 threads)
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <random>
#include <string>
#include <vector>
#include <nlohmann/json.hpp>

#include "spacevla/tinyvla/trainer.hpp"
#include "spacevla/tinyvla/training_memory.hpp"
#include "tinyvla_bench_inputs.hpp"

using namespace spacevla;
using namespace spacevla::tinyvla;

namespace {

constexpr int kBatch = 64;
constexpr int kFovea = 64, kMargin = 2;  // the shipped recipe: --fovea 64, fovea_shift_px 2
constexpr int kValFrames = 32;

struct Usage {
  long minor_faults;
  double system_s;
};
Usage usage_now() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return {u.ru_minflt, double(u.ru_stime.tv_sec) + 1e-6 * double(u.ru_stime.tv_usec)};
}

// One episode of random frames, fovea windows, proprioception, labels (the gripper closing half-way)
// and keypoint targets inside the image, so every loss term of the trainer is active.
EpisodeFrames random_episode(int frames, int image_size, bool train, std::mt19937& rng) {
  EpisodeFrames e;
  e.name = train ? "train" : "val";
  e.instruction = "pick up the object by the green region and place it on the blue region";
  e.train = train;
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f), coord(-0.9f, 0.9f);
  for (int t = 0; t < frames; ++t) {
    cv::Mat3b image(image_size, image_size), fovea(kFovea + 2 * kMargin, kFovea + 2 * kMargin);
    cv::randu(image, cv::Scalar::all(0), cv::Scalar::all(256));
    cv::randu(fovea, cv::Scalar::all(0), cv::Scalar::all(256));
    e.images.push_back(image);
    e.fovea.push_back(fovea);
    e.fovea_origin.emplace_back(80, 80);
    Proprio p{};
    for (float& v : p) v = unit(rng);
    p[kProprioGripper] = t < frames / 2 ? 1.0f : 0.1f;
    e.proprio.push_back(p);
    policy::Action a{};
    for (std::size_t d = 0; d < policy::kGripper; ++d) a[d] = unit(rng);
    a[policy::kGripper] = t < frames / 2 ? 1.0 : 0.0;
    e.labels.push_back(a);
    e.stages.push_back(t < frames / 2 ? policy::TaskStage::kPreGrasp : policy::TaskStage::kPostGrasp);
    KeypointTargets k{};
    for (float& v : k) v = coord(rng);
    e.keypoint_targets.push_back(k);
  }
  return e;
}

// One measurement in this process: two epochs of `steps` steps; the second one's figures.
nlohmann::json child(bool reuse, int steps) {
  if (reuse && !keep_freed_memory_for_reuse()) throw std::runtime_error("mallopt refused a setting");
  torch::set_num_threads(2);
  TinyVlaConfig config;  // the shipped network's shape (assets/policies/tinyvla_anchors)
  config.fovea_size = kFovea;
  LoadedDataset data;
  data.unnorm_key = "bench";
  data.statistics_json = bench::unit_action_statistics_json("bench");
  data.statistics = policy::DatasetStatistics::parse(data.statistics_json, "bench");
  data.fovea = {kFovea, kMargin, 0};
  data.camera = bench::static_camera();  // the recording camera a fovea network needs
  std::mt19937 rng(1);
  data.episodes.push_back(random_episode(steps * kBatch, config.image_size, true, rng));
  data.episodes.push_back(random_episode(kValFrames, config.image_size, false, rng));
  Trainer trainer(config, std::move(data), 1);
  TrainOptions options;  // spacevla train's defaults for the recipe's flags
  options.epochs = 2;
  options.batch = kBatch;
  options.gripper_change_weight = 4;
  Usage at_epoch1{}, at_end{};
  double samples_per_s = 0;
  trainer.train(options, [&](EpochRecord& r) {
    if (r.epoch == 1) at_epoch1 = usage_now();
    samples_per_s = r.samples_per_s;  // excludes the validation
  });
  at_end = usage_now();
  // The epoch-2 counters include its validation (32 frames, no backward): a small share.
  return {{"samples_per_s", samples_per_s},
          {"minor_faults_per_step", double(at_end.minor_faults - at_epoch1.minor_faults) / steps},
          {"system_s_per_step", (at_end.system_s - at_epoch1.system_s) / steps}};
}

nlohmann::json run_child(const std::string& self, bool reuse, int steps) {
  const std::string cmd = "'" + self + "' --child " + (reuse ? "reuse" : "defaults") + " " + std::to_string(steps);
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) throw std::runtime_error("cannot start " + cmd);
  std::string out;
  std::array<char, 4096> buf{};
  while (std::fgets(buf.data(), static_cast<int>(buf.size()), pipe)) out += buf.data();
  if (pclose(pipe) != 0) throw std::runtime_error(cmd + " failed: " + out);
  return nlohmann::json::parse(out);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc == 4 && std::string(argv[1]) == "--child") {
      std::cout << child(std::string(argv[2]) == "reuse", std::max(2, std::atoi(argv[3]))).dump() << std::endl;
      return 0;
    }
    const int steps = argc > 1 ? std::max(2, std::atoi(argv[1])) : 12;
    const int rounds = argc > 2 ? std::max(1, std::atoi(argv[2])) : 2;
    std::vector<char> path(4096);
    const ssize_t n = readlink("/proc/self/exe", path.data(), path.size() - 1);
    if (n <= 0) throw std::runtime_error("cannot read /proc/self/exe");
    const std::string self(path.data(), static_cast<std::size_t>(n));
    nlohmann::json runs[2] = {nlohmann::json::array(), nlohmann::json::array()};
    std::vector<double> sps[2];
    for (int r = 0; r < rounds; ++r)
      for (int reuse = 0; reuse < 2; ++reuse) {  // alternated, so drift on a shared VM hits both
        const auto row = run_child(self, reuse == 1, steps);
        runs[reuse].push_back(row);
        sps[reuse].push_back(row["samples_per_s"].get<double>());
        std::cerr << (reuse ? "reuse   " : "defaults") << " round " << r + 1 << "/" << rounds << ": "
                  << row.dump() << std::endl;
      }
    const double base = median(sps[0]), reuse = median(sps[1]);
    std::cout << nlohmann::json{{"bench", "bench_trainer"},
                                {"network", "128² + 64² fovea (the shipped tinyvla_anchors)"},
                                {"threads", 2},
                                {"batch", kBatch},
                                {"steps_per_epoch", steps},
                                {"glibc_defaults", runs[0]},
                                {"keep_freed_memory_for_reuse", runs[1]},
                                {"median_samples_per_s_defaults", base},
                                {"median_samples_per_s_reuse", reuse},
                                {"ratio_reuse_vs_defaults", base > 0 ? reuse / base : 0.0}}
                     .dump(1)
              << std::endl;
  } catch (const std::exception& e) {
    std::cerr << "bench_trainer: " << e.what() << std::endl;
    return 1;
  }
}
