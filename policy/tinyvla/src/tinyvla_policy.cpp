#include "spacevla/tinyvla/tinyvla_policy.hpp"

#include <cmath>

#include "spacevla/tinyvla/tensors.hpp"

namespace spacevla::tinyvla {
using policy::PolicyError;
using policy::PolicyErrorCode;

TinyVlaPolicy::TinyVlaPolicy(const std::string& checkpoint_dir, TinyVlaPolicyOptions options)
    : TinyVlaPolicy(load_checkpoint(checkpoint_dir), options) {}

TinyVlaPolicy::TinyVlaPolicy(Checkpoint checkpoint, TinyVlaPolicyOptions options)
    : checkpoint_(std::move(checkpoint)), options_(options) {
  const auto stats = policy::DatasetStatistics::parse(checkpoint_.statistics_json, "tinyvla checkpoint");
  normalizer_ = std::make_unique<policy::ActionNormalizer>(stats.at(checkpoint_.unnorm_key).action);
  if (options_.threads > 0) torch::set_num_threads(options_.threads);
  checkpoint_.net->eval();
  const int S = checkpoint_.config.image_size;
  image_u8_ = torch::empty({1, 3, S, S}, torch::kUInt8);
  if (checkpoint_.config.use_depth) depth_ = torch::empty({1, 1, S, S}, torch::kFloat);
  if (const int F = checkpoint_.config.fovea_size; F > 0) fovea_u8_ = torch::empty({1, 3, F, F}, torch::kUInt8);
  if (const int M = checkpoint_.config.mark_window_size; M > 0) mark_u8_ = torch::empty({1, 3, M, M}, torch::kUInt8);
}

policy::PolicyOutput TinyVlaPolicy::predict(const policy::PolicyInput& input, policy::Clock::time_point deadline) {
  if (input.rgb_marked.empty()) throw PolicyError(PolicyErrorCode::kInvalidArgument, "image: empty");
  if (input.instruction.empty()) throw PolicyError(PolicyErrorCode::kInvalidArgument, "instruction: empty");
  if (!input.unnorm_key.empty() && input.unnorm_key != checkpoint_.unnorm_key)
    throw PolicyError(PolicyErrorCode::kInvalidArgument, "unnorm_key: \"" + input.unnorm_key +
                                                             "\" is not this model's (\"" + checkpoint_.unnorm_key + "\")");
  if (checkpoint_.config.use_proprio && !input.robot)
    throw PolicyError(PolicyErrorCode::kInvalidArgument,
                      "robot: missing; this tinyvla model takes the measured TCP pose and gripper opening");
  if (checkpoint_.config.use_depth) {
    if (input.depth_m.empty())
      throw PolicyError(PolicyErrorCode::kInvalidArgument,
                        "depth: missing; this tinyvla model takes the depth frame with the image");
    if (input.depth_m.size() != input.rgb_marked.size())
      throw PolicyError(PolicyErrorCode::kInvalidArgument,
                        "depth: " + std::to_string(input.depth_m.cols) + "x" + std::to_string(input.depth_m.rows) +
                            ", the image is " + std::to_string(input.rgb_marked.cols) + "x" +
                            std::to_string(input.rgb_marked.rows));
  }
  if (const int F = checkpoint_.config.fovea_size; F > 0) {
    const auto& k = checkpoint_.config.fovea_camera.intrinsics;
    if (input.rgb_marked.cols != k.width || input.rgb_marked.rows != k.height)
      throw PolicyError(PolicyErrorCode::kInvalidArgument,
                        "image: " + std::to_string(input.rgb_marked.cols) + "x" + std::to_string(input.rgb_marked.rows) +
                            "; this tinyvla model's fovea is cut from its recording camera's " + std::to_string(k.width) +
                            "x" + std::to_string(k.height) + " frames");
  }
  const auto t0 = policy::Clock::now();
  std::lock_guard<std::mutex> lock(mutex_);
  if (policy::Clock::now() > deadline)
    throw PolicyError(PolicyErrorCode::kDeadlineExceeded, "tinyvla: deadline passed before the prediction started");
  const TinyVlaConfig& cfg = checkpoint_.config;
  downsample_frame(input.rgb_marked, cfg.image_size, &small_);
  put_image(small_, 0, image_u8_);
  if (cfg.use_depth) {
    downsample_depth(input.depth_m, cfg.image_size, &small_depth_);
    put_depth(small_depth_, 0, depth_);
  }
  if (cfg.fovea_size > 0) {
    // A fovea network has use_proprio (its constructor insists), so `robot` was checked above.
    const cv::Point origin = fovea_origin(cfg.fovea_camera, input.robot->T_world_tcp.translation(), cfg.fovea_size, 0);
    cut_window(input.rgb_marked, origin, cfg.fovea_size, &fovea_);
    put_image(fovea_, 0, fovea_u8_);
  }
  if (cfg.mark_window_size > 0) {
    // A mark window implies a fovea: the frame size and `robot` were checked above.
    const cv::Point origin = mark_window_origin(cfg.fovea_camera, input.rgb_marked,
                                                input.robot->T_world_tcp.translation(), cfg.mark_window_size, 0);
    cut_window(input.rgb_marked, origin, cfg.mark_window_size, &mark_);
    put_image(mark_, 0, mark_u8_);
  }
  Proprio raw{};
  if (input.robot) raw = proprio_features(input.robot->T_world_tcp, input.robot->gripper_opening, input.stage);
  const Proprio p = checkpoint_.proprio.apply(raw);
  const auto words = checkpoint_.vocab.encode(input.instruction);
  torch::Tensor chunk_n;
  {
    torch::NoGradGuard no_grad;
    auto proprio = torch::from_blob(const_cast<float*>(p.data()), {1, kProprioDims}, torch::kFloat).clone();
    auto word_t = torch::from_blob(const_cast<int64_t*>(words.data()), {1, static_cast<int64_t>(words.size())},
                                   torch::kInt64)
                      .clone();
    const torch::Tensor fovea = cfg.fovea_size > 0 ? to_float_image(fovea_u8_) : torch::Tensor();
    const torch::Tensor mark = cfg.mark_window_size > 0 ? to_float_image(mark_u8_) : torch::Tensor();
    chunk_n = decode_expectation(
        checkpoint_.net->forward(to_float_image(image_u8_), depth_, fovea, mark, proprio, word_t, nullptr, nullptr))[0];
  }
  std::vector<policy::Action> chunk(static_cast<std::size_t>(cfg.chunk));
  auto acc = chunk_n.accessor<float, 2>();
  for (int k = 0; k < cfg.chunk; ++k)
    for (int d = 0; d < kActionDims; ++d) chunk[k][d] = acc[k][d];

  // Temporal ensemble (normalised space).
  const bool ensemble = options_.temporal_ensemble && !input.episode_id.empty();
  if (!ensemble || input.episode_id != episode_id_ || input.step_index == 0 || input.step_index != last_step_ + 1)
    past_.clear();
  episode_id_ = input.episode_id;
  last_step_ = input.step_index;
  policy::Action mixed = chunk[0];
  if (ensemble) {
    past_.push_back({input.step_index, chunk});
    while (!past_.empty() && past_.front().step <= input.step_index - cfg.chunk) past_.pop_front();
    policy::Action sum{};
    double weights = 0;
    for (const Past& p : past_) {
      const int age = input.step_index - p.step;
      const double w = std::exp(-options_.ensemble_decay * age);
      for (std::size_t d = 0; d < policy::kActionSize; ++d) sum[d] += w * p.chunk[static_cast<std::size_t>(age)][d];
      weights += w;
    }
    for (std::size_t d = 0; d < policy::kActionSize; ++d) mixed[d] = sum[d] / weights;
  }
  auto finish = [&](const policy::Action& n) {
    policy::Action a = normalizer_->unnormalize(n);
    a[policy::kGripper] = policy::gripper_commands_open(a[policy::kGripper]) ? policy::kGripperOpen : policy::kGripperClosed;
    return a;
  };
  policy::PolicyOutput out;
  out.action = finish(mixed);
  out.chunk.reserve(chunk.size());
  for (const auto& c : chunk) out.chunk.push_back(finish(c));
  out.chunk[0] = out.action;  // the chunk starts with what is executed (Policy contract)
  out.inference_ms = std::chrono::duration<double, std::milli>(policy::Clock::now() - t0).count();
  policy::finalize_output("tinyvla", out);
  return out;
}

}  // namespace spacevla::tinyvla
