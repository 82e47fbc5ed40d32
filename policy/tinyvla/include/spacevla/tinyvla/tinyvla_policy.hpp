// The tinyvla backend of the Policy interface (policy_server --backend tinyvla, or in-process in the
// episode runner): loads a checkpoint folder (checkpoint.hpp), predicts a chunk of `chunk` actions per
// step and executes their temporal ensemble (ACT): the action for step t is the weighted mean of the
// predictions for t made at steps t, t-1, ..., t-chunk+1 of the same episode, weight exp(-decay * age)
// (the newest prediction, which saw the latest state, weighs most). Episodes are told apart by
// PolicyInput::episode_id / step_index: a new id, step 0, or a gap in the steps starts afresh; an
// empty id disables ensembling (chunk[0] is executed).
//
// Decoding: each dimension's expected bin value (model.hpp), un-normalised with the checkpoint's
// BOUNDS_Q99 statistics; the gripper (not normalised) is snapped to 0 or 1 at 0.5: the demonstrations
// only ever command fully closed or fully open, and a half-closed command would neither grasp nor release.
#pragma once

#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "spacevla/policy/action_tokenizer.hpp"
#include "spacevla/policy/policy.hpp"
#include "spacevla/tinyvla/checkpoint.hpp"

namespace spacevla::tinyvla {

struct TinyVlaPolicyOptions {
  bool temporal_ensemble = true;
  double ensemble_decay = 0.5;  // per step of age
  // Intra-op threads (Debian's libtorch defaults to 1). torch::set_num_threads is process-wide: the
  // constructor sets it for every torch user in the process; 0 leaves it as it is.
  int threads = 2;
};

class TinyVlaPolicy : public policy::Policy {
 public:
  // Throws std::runtime_error naming the file for a bad checkpoint.
  explicit TinyVlaPolicy(const std::string& checkpoint_dir, TinyVlaPolicyOptions options = {});
  TinyVlaPolicy(Checkpoint checkpoint, TinyVlaPolicyOptions options);

  policy::PolicyOutput predict(const policy::PolicyInput& input, policy::Clock::time_point deadline) override;
  using policy::Policy::predict;
  std::string name() const override { return "tinyvla"; }
  std::vector<std::string> unnorm_keys() const override { return {checkpoint_.unnorm_key}; }
  bool wants_depth() const override { return checkpoint_.config.use_depth; }
  const Checkpoint& checkpoint() const { return checkpoint_; }

 private:
  Checkpoint checkpoint_;
  TinyVlaPolicyOptions options_;
  std::unique_ptr<policy::ActionNormalizer> normalizer_;
  std::mutex mutex_;
  // Temporal ensemble state of the current episode.
  std::string episode_id_;
  int last_step_ = -1;
  struct Past {
    int step;                           // when it was predicted
    std::vector<policy::Action> chunk;  // normalised
  };
  std::deque<Past> past_;
  cv::Mat3b small_;
  torch::Tensor image_u8_;
  DepthMm small_depth_;
  torch::Tensor depth_;  // (1, 1, S, S) metres; undefined for a network without depth
  cv::Mat3b fovea_;
  torch::Tensor fovea_u8_;  // (1, 3, F, F); undefined for a network without a fovea
  cv::Mat3b mark_;
  torch::Tensor mark_u8_;   // (1, 3, M, M); undefined for a network without a mark window
};

}  // namespace spacevla::tinyvla
