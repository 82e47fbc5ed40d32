// Trains tinyvla on a LoadedDataset (dataset.hpp): AdamW with a cosine learning-rate decay over the
// epoch count or the wall-clock budget, whichever ends first (with a budget the decay follows the
// clock, so a call ends on time however the machine's speed drifts), soft cross-entropy
// against Gaussian-smoothed bin targets for every (chunk step, dimension), plus keypoint_weight x a
// heatmap cross-entropy that puts keypoints 0 / 1 / 2 on the grasp mark, the place mark and the TCP
// (features.hpp KeypointTargets; mark_heatmap_loss) and, for a fovea network, the same loss putting the
// fovea's keypoints 0 / 1 on the marks in window coordinates (train_keypoint_loss is their sum), the
// gripper's term weighted gripper_change_weight x where the label changes the gripper's state,
// roll's and pitch's weighted tilt_weight x where the label tilts the tool,
// random-shift (±shift_px,
// border replicated) and mild brightness / contrast augmentation (no hue jitter: it would confuse the
// green and blue marks), per-epoch validation on the val split:
//   * val_loss: the same loss on every val_stride-th val frame;
//   * translation_error_cm: mean 100 ||dp_pred - dp_label|| of the next step (chunk[0], offline);
//   * grasp_mark_error_px / place_mark_error_px / tcp_keypoint_error_px: keypoint 0 / 1 / 2 to its
//     target (KeypointTargets), pixels at the input size (when the data has annotations);
//     fovea_grasp_mark_error_px: the fovea's keypoint 0 to the grasp mark, pixels of the full frame;
//   * grasp_error_cm / place_error_cm: the paper's event-level action error (docs/DESIGN.md §7), the
//     same at each val episode's grasp event (the first step whose label closes the gripper) and place
//     event (the first later step whose label opens it).
// The trainer owns the network; DAgger appends episodes between train() calls and trains on.
#pragma once

#include <functional>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "spacevla/policy/action_tokenizer.hpp"
#include "spacevla/tinyvla/checkpoint.hpp"
#include "spacevla/tinyvla/dataset.hpp"

namespace spacevla::tinyvla {

struct TrainOptions {
  int epochs = 20;
  double budget_minutes = 0;  // wall-clock limit for this train() call; 0 = none
  int batch = 64;
  double learning_rate = 1e-3;
  double final_learning_rate = 5e-5;
  double weight_decay = 1e-4;
  // +-2 px at 128² is about +-1 cm on the table: the static camera's pixel -> table mapping is part of
  // what the network learns, so larger shifts cost aiming precision (the probe's +-4 px at 96² was
  // +-3 cm); kept non-zero against memorising pixel-exact backgrounds.
  int shift_px = 2;
  double keypoint_weight = 1.0;  // 0: keypoints unsupervised
  double brightness = 0.05;   // additive, in [0, 1] intensity units, uniform +-
  double contrast = 0.1;      // multiplicative, uniform 1 +-
  double sigma_bins = 1.5;    // target smoothing
  // Weight of the gripper's loss where its label differs from the gripper's state (open but told to
  // close, or closed and told to open; any chunk step; label_changes_gripper below). Why: the
  // decision to start closing is one frame per demonstration among ~120, and a policy at the grasp
  // pose that never closes is what the traces show (docs/DESIGN.md §3). 1: every frame alike.
  double gripper_change_weight = 1.0;
  // Weight of the roll and pitch losses where the label tilts the tool (|droll| or |dpitch| at least
  // kTiltLabelMinRad: a side grasp's tilt; top-down grasps turn about z). Why: a side grasp is
  // decided in the first step, from the initial frame, and a policy that starts its tilt hesitantly
  // (an expected roll of a third of the limit) misses the grasp. Measured at 4: more first steps at
  // the limit, no more side grasps completed (docs/DESIGN.md §3). 1: every frame alike.
  double tilt_weight = 1.0;
  int val_stride = 2;
  uint64_t seed = 0;
};

// The expert tilts a side grasp at the controller's per-step limit (0.06 rad). Measured on 200 DART
// episodes (collect --dart-sigma-rad 0.02): of the labels whose |roll| or |pitch| is at least this,
// 1,549 are side grasps' (18 % of their frames) and 400 top-down grasps' corrections (1.9 %); at
// 0.03 the top-down ones would be 25 % of their frames.
inline constexpr double kTiltLabelMinRad = 0.055;

// The gripper's state, as gripper_change_weight reads it, is open only near full opening: closed on
// the thermos it still reads 0.70 of its opening (its body 0.82), where the other parts read
// 0.04-0.20. With the state read at 0.5 (until 2026-12-24) every frame carrying the thermos counted
// as a change (label "closed", state "open": 80-90 frames an episode, 4-7 for the others) and its
// release as none, so the weight taught the thermos never to be let go. Measured on 250 DART
// episodes: after three open commands the opening is at least 0.99999 in 99 % of frames; closed
// on a part, at most 0.817.
inline constexpr double kGripperOpenStateMin = 0.9;

// Whether a label's gripper command (policy::gripper_commands_open) differs from the state of a gripper
// at `opening` (proprioception, 0 closed .. 1 open): the start of a close or of a release.
inline bool label_changes_gripper(double label_gripper, double opening) {
  return policy::gripper_commands_open(label_gripper) != (opening >= kGripperOpenStateMin);
}

struct EpochRecord {
  int epoch = 0;        // 1-based, counted over all train() calls
  int round = 0;        // DAgger round (0: the demonstrations)
  double train_loss = 0;       // the action loss (cross-entropy), comparable across keypoint weights
  double train_keypoint_loss = 0;
  double val_loss = 0;
  double translation_error_cm = 0;
  double grasp_error_cm = 0, place_error_cm = 0;
  double grasp_mark_error_px = -1, place_mark_error_px = -1;  // -1: no val frame shows that mark
  double tcp_keypoint_error_px = -1;
  double fovea_grasp_mark_error_px = -1;  // the fovea's keypoint 0 to the grasp mark, frame pixels; -1: none
  double samples_per_s = 0;
  double elapsed_s = 0;  // since the trainer was made
  double learning_rate = 0;
  std::size_t train_frames = 0;
  bool last_of_call = false;  // the last epoch of this train() call (its epochs or its budget ran out)
  std::optional<double> closed_loop_success;  // when an evaluator ran (experiments' train command)
};

struct TrainProgress {
  int epoch = 0, epochs = 0;
  long step = 0, steps = 0;  // within this train() call
  double loss = 0;           // running mean
  double samples_per_s = 0;
  double eta_s = 0;
};

// The keypoint loss: keypoint k's softmax over the feature cells, log_maps (B, K, H, W), against a
// Gaussian of sigma_cells cells around target k, marks (B, 2 T) image-normalised (KeypointTargets), NaN
// where the frame does not show it: cross-entropy, averaged over the (frame, target) pairs that have
// one; 0 when none has. Why a heatmap and not a distance on the expected position: a fresh network's maps are
// flat, and the expectation's gradient is then ~1/cells per logit; the cross-entropy's is O(1) on the
// cells around the mark, so the keypoint finds it in a few hundred steps instead of many thousand.
torch::Tensor mark_heatmap_loss(const torch::Tensor& log_maps, const torch::Tensor& marks, double sigma_cells = 1.0);

class Trainer {
 public:
  // Takes the dataset (moved in). The vocabulary and the proprioception normaliser come from its train
  // split; `config.vocab_size` is set from the vocabulary, and with use_depth the field of view from
  // the data (which must have been loaded with depth: std::invalid_argument otherwise).
  Trainer(TinyVlaConfig config, LoadedDataset data, uint64_t seed);

  // Trains; calls `on_epoch` after each epoch's validation (it may run a closed-loop evaluation and
  // set closed_loop_success), `on_progress` every few steps.
  void train(const TrainOptions& options, const std::function<void(EpochRecord&)>& on_epoch = {},
             const std::function<void(const TrainProgress&)>& on_progress = {});

  // Adds an episode (e.g. DAgger: the states the policy visited, labelled by the expert) to the train
  // split; its images (and, for a depth network, its depth frames) must be image_size² already.
  void add_episode(EpisodeFrames episode);
  void set_round(int round) { round_ = round; }

  // Starts from `checkpoint`'s weights (fine-tuning, or going on after an earlier run). Throws
  // std::invalid_argument when its network's shape differs (config or vocabulary size).
  void load_weights(const Checkpoint& checkpoint);

  EpochRecord validate();
  // A checkpoint of the current weights (shares the network: copy before training on).
  Checkpoint checkpoint() const;
  Checkpoint snapshot() const;  // deep copy of the weights
  const std::vector<EpochRecord>& history() const { return history_; }
  const LoadedDataset& data() const { return data_; }
  TinyVlaNet net() const { return net_; }

 private:
  struct Index {
    int episode;
    int step;
  };
  void rebuild_index();
  struct Batch {
    torch::Tensor images_u8, depth, fovea_u8, proprio, words, targets, marks, fovea_marks;
    torch::Tensor gripper_change;  // (B, chunk) 1 where the label's gripper differs from the state's, else 0
    torch::Tensor tilt;            // (B, chunk) 1 where the label's |roll| or |pitch| >= kTiltLabelMinRad, else 0
    torch::Tensor mark_u8;         // (B, 3, M, M) the mark window
  };
  // depth, fovea_u8, fovea_marks ((B, 4): grasp and place mark in window coordinates) and mark_u8:
  // undefined unless the network takes them.
  void fill_batch(const std::vector<Index>& batch, bool augment, Batch& out);
  // The soft cross-entropy of every (sample, chunk step, dimension): (B, chunk, 7).
  torch::Tensor cross_entropy(const torch::Tensor& logits, const torch::Tensor& targets, double sigma_bins) const;
  torch::Tensor loss_of(const torch::Tensor& logits, const torch::Tensor& targets, double sigma_bins) const {
    return cross_entropy(logits, targets, sigma_bins).mean();
  }


  TinyVlaConfig config_;
  LoadedDataset data_;
  InstructionVocab vocab_;
  ProprioNormalizer proprio_;
  std::unique_ptr<policy::ActionNormalizer> normalizer_;
  TinyVlaNet net_{nullptr};
  std::unique_ptr<torch::optim::AdamW> optimizer_;
  std::mt19937_64 rng_;
  std::vector<Index> train_index_, val_index_;
  std::vector<std::vector<policy::Action>> normalized_labels_;  // per episode
  std::vector<std::vector<int64_t>> words_;                     // per episode
  std::vector<EpochRecord> history_;
  int round_ = 0;
  double sigma_bins_ = 1.5;
  int shift_px_ = 3;
  int val_stride_ = 2;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace spacevla::tinyvla
