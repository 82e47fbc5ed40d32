// spacevla train: tinyvla (policy/tinyvla) on a collected dataset. Writes to --out:
//   best/         the checkpoint with the best validation score (closed-loop success when evaluated,
//                 else the lowest validation loss), a folder policy_server --backend tinyvla loads;
//   last/         the last epoch's checkpoint;
//   training.json the options, the data, every epoch's record (losses, event-level errors, samples/s);
//   loss_curve.png train / val loss and the event-level errors per epoch.
// A bad dataset (missing files, wrong sizes, statistics absent) is an error naming the file, and
// nothing is written.
#pragma once

#include <string>

#include "spacevla/tinyvla/model.hpp"
#include "spacevla/tinyvla/trainer.hpp"

namespace spacevla::experiments {

struct TrainCommandOptions {
  std::string data_dir;
  std::string out_dir = "out/train";
  tinyvla::TinyVlaConfig model;
  tinyvla::TrainOptions train;
  std::string init_dir;  // start from this checkpoint's weights
  // A fovea network's random shift of its window, +- pixels of the full frame (model.fovea_size > 0).
  int fovea_shift_px = 2;
  int threads = 2;
  bool quiet = false;
  // Closed loop (needs the simulator): after the demonstrations' epochs, and after each DAgger round,
  // eval_episodes held-out episodes (the val split's seeds) are run with the policy acting; the best
  // checkpoint is chosen by their full-task success (ties: validation loss).
  int eval_episodes = 0;
  // DAgger: rounds x dagger_episodes rollouts of the current policy on fresh seeds (never the val
  // split's), every visited state labelled by the expert, aggregated, then dagger_epochs more epochs.
  int dagger_rounds = 0;
  int dagger_episodes = 40;
  int dagger_epochs = 3;
  int dagger_max_steps = 200;
  uint64_t dagger_seed = 1000000;
  int workers = 2;  // closed-loop episodes in parallel (each policy copy then uses 1 thread)
  std::string assets_dir;
};

// Returns the process exit code (0 ok, 2 bad input).
int run_train(const TrainCommandOptions& options);

// The loss-curve picture of a training history.
void write_loss_curve(const std::vector<tinyvla::EpochRecord>& history, const std::string& png_path);

}  // namespace spacevla::experiments
