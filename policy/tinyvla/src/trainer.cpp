#include "spacevla/tinyvla/trainer.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "spacevla/tinyvla/tensors.hpp"

namespace spacevla::tinyvla {
namespace {
constexpr double kPi = 3.14159265358979323846;
double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}
}  // namespace

Trainer::Trainer(TinyVlaConfig config, LoadedDataset data, uint64_t seed)
    : config_(config), data_(std::move(data)), rng_(seed), start_(std::chrono::steady_clock::now()) {
  torch::manual_seed(seed);
  // Vocabulary and proprioception statistics from the train split only.
  std::vector<double> sum(kProprioDims, 0), sum2(kProprioDims, 0);
  std::size_t n = 0;
  for (const auto& e : data_.episodes) {
    if (!e.train) continue;
    vocab_.add(e.instruction);
    for (const Proprio& p : e.proprio) {
      for (int i = 0; i < kProprioDims; ++i) {
        sum[i] += p[i];
        sum2[i] += double(p[i]) * p[i];
      }
      ++n;
    }
  }
  for (int i = 0; i < kProprioDims; ++i) {
    const double mean = sum[i] / double(std::max<std::size_t>(n, 1));
    proprio_.mean[i] = static_cast<float>(mean);
    proprio_.std[i] = static_cast<float>(std::sqrt(std::max(0.0, sum2[i] / double(std::max<std::size_t>(n, 1)) - mean * mean)));
  }
  config_.vocab_size = vocab_.size();
  if (config_.use_depth) {
    if (!data_.depth)
      throw std::invalid_argument("tinyvla: a depth network needs a dataset loaded with depth (collect --depth)");
    config_.tan_half_fov_x = data_.tan_half_fov_x;
    config_.tan_half_fov_y = data_.tan_half_fov_y;
  }
  if (config_.fovea_size > 0) {
    if (data_.fovea.size != config_.fovea_size || !data_.camera)
      throw std::invalid_argument("tinyvla: a fovea network of " + std::to_string(config_.fovea_size) +
                                  " px needs a dataset loaded with that fovea (load_dataset FoveaLoad), has " +
                                  std::to_string(data_.fovea.size));
    config_.fovea_camera = *data_.camera;
  }
  if (config_.mark_window_size > 0 && data_.fovea.mark_size != config_.mark_window_size)
    throw std::invalid_argument("tinyvla: a mark-window network of " + std::to_string(config_.mark_window_size) +
                                " px needs a dataset loaded with that mark window (FoveaLoad mark_size), has " +
                                std::to_string(data_.fovea.mark_size));
  normalizer_ = std::make_unique<policy::ActionNormalizer>(data_.statistics.at(data_.unnorm_key).action);
  net_ = TinyVlaNet(config_);
  rebuild_index();
}

void Trainer::rebuild_index() {
  train_index_.clear();
  val_index_.clear();
  normalized_labels_.resize(data_.episodes.size());
  words_.resize(data_.episodes.size());
  for (std::size_t e = 0; e < data_.episodes.size(); ++e) {
    const auto& ep = data_.episodes[e];
    if (normalized_labels_[e].size() != ep.labels.size()) {
      normalized_labels_[e].clear();
      for (const auto& a : ep.labels) normalized_labels_[e].push_back(normalizer_->normalize(a));
      words_[e] = vocab_.encode(ep.instruction);
    }
    for (std::size_t t = 0; t < ep.images.size(); ++t)
      (ep.train ? train_index_ : val_index_).push_back({static_cast<int>(e), static_cast<int>(t)});
  }
}

void Trainer::add_episode(EpisodeFrames episode) {
  if (episode.images.empty()) return;
  if (episode.keypoint_targets.size() != episode.images.size())
    episode.keypoint_targets.assign(episode.images.size(), no_keypoint_targets());
  if (config_.use_depth && episode.depth.size() != episode.images.size())
    throw std::invalid_argument("tinyvla: an added episode without one depth frame per image, for a depth network");
  if (config_.fovea_size > 0 && (episode.fovea.size() != episode.images.size() ||
                                 episode.fovea_origin.size() != episode.images.size()))
    throw std::invalid_argument("tinyvla: an added episode without one fovea window per image, for a fovea network");
  if (config_.mark_window_size > 0 && episode.mark_window.size() != episode.images.size())
    throw std::invalid_argument("tinyvla: an added episode without one mark window per image, for a mark-window network");
  // Stored windows are the network's side plus the shift margin on each side.
  auto check_sides = [&](const std::vector<cv::Mat3b>& windows, int size, const char* what) {
    const int side = size + 2 * data_.fovea.margin;
    for (const auto& w : windows)
      if (w.rows != side || w.cols != side)
        throw std::invalid_argument(std::string("tinyvla: an added episode's ") + what + " windows are " +
                                    std::to_string(w.cols) + " px, this dataset's " + std::to_string(side));
  };
  check_sides(episode.fovea, config_.fovea_size, "fovea");
  check_sides(episode.mark_window, config_.mark_window_size, "mark");
  episode.train = true;
  data_.episodes.push_back(std::move(episode));
  rebuild_index();
}

void Trainer::fill_batch(const std::vector<Index>& batch, bool augment, Batch& out) {
  const int64_t B = static_cast<int64_t>(batch.size());
  const int S = config_.image_size, K = config_.chunk, F = config_.fovea_size;
  auto& [images_u8, depth, fovea_u8, proprio, words, targets, marks, fovea_marks, gripper_change, tilt, mark_u8] = out;
  images_u8 = torch::empty({B, 3, S, S}, torch::kUInt8);
  fovea_u8 = F > 0 ? torch::empty({B, 3, F, F}, torch::kUInt8) : torch::Tensor();
  fovea_marks = F > 0 ? torch::empty({B, 4}, torch::kFloat) : torch::Tensor();
  const int M = config_.mark_window_size;
  mark_u8 = M > 0 ? torch::empty({B, 3, M, M}, torch::kUInt8) : torch::Tensor();
  depth = config_.use_depth ? torch::empty({B, 1, S, S}, torch::kFloat) : torch::Tensor();
  proprio = torch::empty({B, kProprioDims}, torch::kFloat);
  words = torch::empty({B, static_cast<int64_t>(InstructionVocab::kMaxWords)}, torch::kInt64);
  targets = torch::empty({B, K, kActionDims}, torch::kFloat);
  marks = torch::empty({B, 2 * kKeypointTargets}, torch::kFloat);
  gripper_change = torch::zeros({B, K}, torch::kFloat);
  auto g_acc = gripper_change.accessor<float, 2>();
  tilt = torch::zeros({B, K}, torch::kFloat);
  auto tilt_acc = tilt.accessor<float, 2>();
  auto m_acc = marks.accessor<float, 2>();
  auto p_acc = proprio.accessor<float, 2>();
  auto w_acc = words.accessor<int64_t, 2>();
  auto t_acc = targets.accessor<float, 3>();
  for (int64_t b = 0; b < B; ++b) {
    const auto& ep = data_.episodes[static_cast<std::size_t>(batch[b].episode)];
    const int t = batch[b].step;
    int dx = 0, dy = 0;
    if (augment && shift_px_ > 0) {
      std::uniform_int_distribution<int> s(-shift_px_, shift_px_);
      dx = s(rng_);
      dy = s(rng_);
    }
    put_image(ep.images[static_cast<std::size_t>(t)], b, images_u8, dx, dy);
    if (config_.use_depth) put_depth(ep.depth[static_cast<std::size_t>(t)], b, depth, dx, dy);
    // The targets move with the image: put_image moves content by (+dx, +dy) pixels of S.
    const KeypointTargets m =
        ep.keypoint_targets.empty() ? no_keypoint_targets() : ep.keypoint_targets[static_cast<std::size_t>(t)];
    for (int i = 0; i < 2 * kKeypointTargets; ++i)
      m_acc[b][i] = m[static_cast<std::size_t>(i)] + 2.0f * float(i % 2 ? dy : dx) / float(S);
    // A window's own random shift: where its sub-window starts in the stored one (margin pixels each
    // side; the same margin for the fovea and the mark window).
    auto window_shift = [&] {
      const int margin = data_.fovea.margin;
      if (!augment || margin == 0) return cv::Point(margin, margin);
      std::uniform_int_distribution<int> s(0, 2 * margin);
      const int ox = s(rng_);
      return cv::Point(ox, s(rng_));
    };
    if (F > 0) {
      const cv::Point shift = window_shift();
      const auto ti = static_cast<std::size_t>(t);
      put_image(ep.fovea[ti](cv::Rect(shift.x, shift.y, F, F)), b, fovea_u8);
      const cv::Point origin = ep.fovea_origin[ti] + shift;
      const auto& cam = config_.fovea_camera.intrinsics;
      auto fm = fovea_marks.accessor<float, 2>();
      for (int k = 0; k < 2; ++k) {
        const auto w = window_target(m[2 * k], m[2 * k + 1], cam.width, cam.height, origin, F);
        fm[b][2 * k] = w[0];
        fm[b][2 * k + 1] = w[1];
      }
    }
    if (M > 0) {
      const cv::Point shift = window_shift();
      put_image(ep.mark_window[static_cast<std::size_t>(t)](cv::Rect(shift.x, shift.y, M, M)), b, mark_u8);
    }
    const Proprio p = proprio_.apply(ep.proprio[static_cast<std::size_t>(t)]);
    for (int i = 0; i < kProprioDims; ++i) p_acc[b][i] = p[i];
    const auto& w = words_[static_cast<std::size_t>(batch[b].episode)];
    for (std::size_t i = 0; i < w.size(); ++i) w_acc[b][static_cast<int64_t>(i)] = w[i];
    const auto& labels = normalized_labels_[static_cast<std::size_t>(batch[b].episode)];
    for (int k = 0; k < K; ++k) {
      // Past the episode's end the last label repeats (the expert's final "hold, open" step).
      const std::size_t tk = std::min<std::size_t>(static_cast<std::size_t>(t + k), labels.size() - 1);
      const auto& a = labels[tk];
      for (int d = 0; d < kActionDims; ++d) t_acc[b][k][d] = static_cast<float>(a[static_cast<std::size_t>(d)]);
      // The masks read the raw label: the gripper against the raw opening of this frame, the tilt in rad.
      const auto& raw = ep.labels[tk];
      const double opening = ep.proprio[static_cast<std::size_t>(t)][kProprioGripper];
      g_acc[b][k] = label_changes_gripper(raw[policy::kGripper], opening) ? 1.0f : 0.0f;
      const double tilt_rad = std::max(std::abs(raw[policy::kDroll]), std::abs(raw[policy::kDpitch]));
      tilt_acc[b][k] = tilt_rad >= kTiltLabelMinRad ? 1.0f : 0.0f;
    }
  }
}

torch::Tensor Trainer::cross_entropy(const torch::Tensor& logits, const torch::Tensor& targets,
                                     double sigma_bins) const {
  const auto soft = gaussian_bin_targets(targets, sigma_bins);
  return -(soft * torch::log_softmax(logits, -1)).sum(-1);
}

torch::Tensor mark_heatmap_loss(const torch::Tensor& log_maps, const torch::Tensor& marks, double sigma_cells) {
  // One vectorised pass over the T supervised keypoints (no per-keypoint gathers: index_select and its
  // backward over the (B, K, H, W) maps cost as much as the rest of the step).
  const int64_t H = log_maps.size(2), W = log_maps.size(3);
  const int64_t T = std::min<int64_t>(marks.size(1) / 2, log_maps.size(1));
  const auto xy = marks.narrow(1, 0, 2 * T).view({marks.size(0), T, 2});
  const auto mx = xy.select(2, 0), my = xy.select(2, 1);  // (B, T)
  const auto valid = (torch::isfinite(mx) & torch::isfinite(my)).to(torch::kFloat);
  const auto pairs = valid.sum();
  const auto xs = keypoint_cell_centres(W), ys = keypoint_cell_centres(H);
  const double sx = sigma_cells * 2.0 / double(W), sy = sigma_cells * 2.0 / double(H);
  const auto gx = torch::exp(-(xs.view({1, 1, W}) - torch::nan_to_num(mx, 0.0).unsqueeze(-1)).pow(2) / (2 * sx * sx));
  const auto gy = torch::exp(-(ys.view({1, 1, H}) - torch::nan_to_num(my, 0.0).unsqueeze(-1)).pow(2) / (2 * sy * sy));
  auto target = gy.unsqueeze(3) * gx.unsqueeze(2);  // (B, T, H, W)
  target = target / target.sum({2, 3}, true).clamp_min(1e-12) * valid.view({-1, T, 1, 1});
  return -(target * log_maps.narrow(1, 0, T)).sum() / pairs.clamp_min(1.0);
}

void Trainer::train(const TrainOptions& options, const std::function<void(EpochRecord&)>& on_epoch,
                    const std::function<void(const TrainProgress&)>& on_progress) {
  if (options.keypoint_weight > 0 && config_.keypoints < kKeypointTargets)
    throw std::invalid_argument("tinyvla: keypoint_weight > 0 needs at least " + std::to_string(kKeypointTargets) +
                                " keypoints (grasp mark, place mark, TCP)");
  shift_px_ = options.shift_px;
  val_stride_ = options.val_stride;
  sigma_bins_ = options.sigma_bins;
  if (!optimizer_)
    optimizer_ = std::make_unique<torch::optim::AdamW>(
        net_->parameters(), torch::optim::AdamWOptions(options.learning_rate).weight_decay(options.weight_decay));
  const auto call_start = std::chrono::steady_clock::now();
  const long steps_per_epoch = static_cast<long>((train_index_.size() + options.batch - 1) / options.batch);
  const long planned = steps_per_epoch * options.epochs;
  const double budget_s = options.budget_minutes * 60.0;
  long step = 0;
  // How far the call is, in [0, 1]: the steps done over the epochs' steps, or with a budget the time
  // spent over it if that is further, so the call ends on time however the machine's speed changes.
  // (It once planned the steps from the first 30 steps' speed: "30 min" calls then ran 23 to 37 min on
  // a VM whose speed drifted between 175 and 330 samples/s.)
  auto progress_now = [&] {
    double p = double(step) / double(std::max(planned, 1L));
    if (budget_s > 0) p = std::max(p, seconds_since(call_start) / budget_s);
    return std::min(1.0, p);
  };
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  for (int epoch = 0; epoch < options.epochs; ++epoch) {
    net_->train();
    std::vector<Index> order = train_index_;
    std::shuffle(order.begin(), order.end(), rng_);
    double loss_sum = 0, keypoint_sum = 0;
    long loss_n = 0;
    const auto epoch_start = std::chrono::steady_clock::now();
    std::size_t samples = 0;
    bool out_of_time = false;
    double lr = options.learning_rate;
    for (std::size_t i = 0; i < order.size(); i += static_cast<std::size_t>(options.batch)) {
      lr = options.final_learning_rate +
           0.5 * (options.learning_rate - options.final_learning_rate) * (1 + std::cos(kPi * progress_now()));
      for (auto& group : optimizer_->param_groups())
        static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
      std::vector<Index> batch(order.begin() + static_cast<long>(i),
                               order.begin() + static_cast<long>(std::min(order.size(), i + options.batch)));
      Batch in;
      fill_batch(batch, true, in);
      const auto& [images_u8, depth, fovea_u8, proprio, words, targets, marks, fovea_marks, gripper_change, tilt, mark_u8] = in;
      auto images = to_float_image(images_u8);
      const int64_t B = images.size(0);
      std::vector<float> gain(static_cast<std::size_t>(B)), bias(static_cast<std::size_t>(B));
      for (int64_t b = 0; b < B; ++b) {
        gain[static_cast<std::size_t>(b)] = 1.0f + static_cast<float>(options.contrast) * unit(rng_);
        bias[static_cast<std::size_t>(b)] = static_cast<float>(options.brightness) * unit(rng_);
      }
      auto g = torch::from_blob(gain.data(), {B, 1, 1, 1}).clone();
      auto bi = torch::from_blob(bias.data(), {B, 1, 1, 1}).clone();
      images = ((images - 0.5) * g + 0.5 + bi).clamp(0.0, 1.0);
      torch::Tensor fovea;  // the same brightness and contrast as its frame
      if (fovea_u8.defined()) fovea = ((to_float_image(fovea_u8) - 0.5) * g + 0.5 + bi).clamp(0.0, 1.0);
      torch::Tensor mark_window;
      if (mark_u8.defined()) mark_window = ((to_float_image(mark_u8) - 0.5) * g + 0.5 + bi).clamp(0.0, 1.0);
      torch::Tensor log_maps, fovea_log_maps;
      const auto ce = cross_entropy(
          net_->forward(images, depth, fovea, mark_window, proprio, words, &log_maps, &fovea_log_maps), targets,
          options.sigma_bins);  // (B, K, 7)
      auto action_loss = ce.mean();
      auto loss = action_loss;
      if (options.gripper_change_weight != 1.0) {
        // Only the gripper's term changes: (w - 1) x its cross-entropy where the label changes the state.
        const auto extra = (options.gripper_change_weight - 1.0) * gripper_change * ce.select(2, policy::kGripper);
        loss = loss + extra.sum() / double(ce.numel());
      }
      if (options.tilt_weight != 1.0) {
        // Only roll and pitch change, and only where the label tilts the tool (a side grasp's tilt).
        const auto tilt_ce = ce.select(2, policy::kDroll) + ce.select(2, policy::kDpitch);
        loss = loss + (options.tilt_weight - 1.0) * (tilt * tilt_ce).sum() / double(ce.numel());
      }
      if (options.keypoint_weight > 0) {
        auto kl = mark_heatmap_loss(log_maps, marks);
        if (fovea.defined()) kl = kl + mark_heatmap_loss(fovea_log_maps, fovea_marks);
        keypoint_sum += kl.item<double>();
        loss = loss + options.keypoint_weight * kl;
      }
      optimizer_->zero_grad();
      loss.backward();
      optimizer_->step();
      loss_sum += action_loss.item<double>();
      ++loss_n;
      ++step;
      samples += static_cast<std::size_t>(B);
      if (on_progress && (step % 10 == 0)) {
        TrainProgress pr;
        pr.epoch = epoch + 1;
        pr.epochs = options.epochs;
        pr.step = step;
        pr.loss = loss_sum / double(loss_n);
        pr.samples_per_s = double(samples) / std::max(1e-9, seconds_since(epoch_start));
        const double done = std::max(progress_now(), 1e-9);
        pr.steps = std::max(step, static_cast<long>(double(step) / done));  // at this pace
        pr.eta_s = seconds_since(call_start) / done * (1.0 - done);
        on_progress(pr);
      }
      if (budget_s > 0 && seconds_since(call_start) >= budget_s) {
        out_of_time = true;  // checked after a step, so the epoch it ends in is validated as the last
        break;
      }
    }
    EpochRecord record = validate();
    record.epoch = static_cast<int>(history_.size()) + 1;
    record.round = round_;
    record.train_loss = loss_sum / double(std::max(1L, loss_n));
    record.train_keypoint_loss = keypoint_sum / double(std::max(1L, loss_n));
    record.samples_per_s = double(samples) / std::max(1e-9, seconds_since(epoch_start));
    record.elapsed_s = seconds_since(start_);
    record.learning_rate = lr;
    record.train_frames = train_index_.size();
    record.last_of_call = out_of_time || epoch + 1 == options.epochs;
    if (on_epoch) on_epoch(record);
    history_.push_back(record);
    if (out_of_time) break;
  }
}

EpochRecord Trainer::validate() {
  EpochRecord r;
  net_->eval();
  torch::NoGradGuard no_grad;
  enum Kind { kPlain, kGraspEvent, kPlaceEvent };
  struct Item {
    Index index;
    Kind kind;
  };
  std::vector<Item> items;
  for (std::size_t i = 0; i < val_index_.size(); i += static_cast<std::size_t>(std::max(1, val_stride_)))
    items.push_back({val_index_[i], kPlain});
  // The event steps of each val episode: the first label that closes the gripper, the first later one
  // that opens it.
  for (std::size_t e = 0; e < data_.episodes.size(); ++e) {
    const auto& ep = data_.episodes[e];
    if (ep.train) continue;
    int grasp = -1, place = -1;
    for (std::size_t t = 0; t < ep.labels.size(); ++t) {
      const double g = ep.labels[t][policy::kGripper];
      if (grasp < 0 && g < 0.5) grasp = static_cast<int>(t);
      if (grasp >= 0 && place < 0 && g > 0.5) place = static_cast<int>(t);
    }
    if (grasp >= 0) items.push_back({{static_cast<int>(e), grasp}, kGraspEvent});
    if (place >= 0) items.push_back({{static_cast<int>(e), place}, kPlaceEvent});
  }
  double loss_sum = 0, sum[3] = {0, 0, 0}, mark_sum[kKeypointTargets] = {};
  long loss_n = 0, count[3] = {0, 0, 0}, mark_n[kKeypointTargets] = {};
  double fovea_sum = 0;
  long fovea_n = 0;
  const std::size_t B = 128;
  for (std::size_t i = 0; i < items.size(); i += B) {
    std::vector<Index> batch;
    std::vector<int64_t> plain;
    for (std::size_t j = i; j < std::min(items.size(), i + B); ++j) {
      if (items[j].kind == kPlain) plain.push_back(static_cast<int64_t>(batch.size()));
      batch.push_back(items[j].index);
    }
    Batch in;
    fill_batch(batch, false, in);
    const auto& [images_u8, depth, fovea_u8, proprio, words, targets, marks, fovea_marks, gripper_change, tilt, mark_u8] = in;
    auto logits = net_->forward(to_float_image(images_u8), depth,
                                fovea_u8.defined() ? to_float_image(fovea_u8) : torch::Tensor(),
                                mark_u8.defined() ? to_float_image(mark_u8) : torch::Tensor(), proprio, words,
                                nullptr, nullptr);
    const torch::Tensor keypoints_xy = net_->last_keypoints();
    const torch::Tensor decoded = decode_expectation(logits);  // (b, K, 7) normalised
    auto pa = decoded.accessor<float, 3>();
    auto ka = keypoints_xy.accessor<float, 3>();
    auto ma = marks.accessor<float, 2>();
    for (std::size_t j = 0; j < batch.size(); ++j) {
      const auto& ep = data_.episodes[static_cast<std::size_t>(batch[j].episode)];
      policy::Action n{};
      for (int d = 0; d < kActionDims; ++d) n[static_cast<std::size_t>(d)] = pa[static_cast<int64_t>(j)][0][d];
      const policy::Action a = normalizer_->unnormalize(n);
      const policy::Action& ref = ep.labels[static_cast<std::size_t>(batch[j].step)];
      const double e_cm =
          100.0 * std::sqrt(std::pow(a[0] - ref[0], 2) + std::pow(a[1] - ref[1], 2) + std::pow(a[2] - ref[2], 2));
      const int kind = items[i + j].kind;
      sum[kind] += e_cm;
      ++count[kind];
      if (kind != kPlain) continue;
      for (int k = 0; k < kKeypointTargets && k < config_.keypoints; ++k) {
        const auto bj = static_cast<int64_t>(j);
        if (!std::isfinite(ma[bj][2 * k])) continue;
        // Image-normalised units -> pixels at the input size: x (S / 2).
        mark_sum[k] += std::hypot(ka[bj][k][0] - ma[bj][2 * k], ka[bj][k][1] - ma[bj][2 * k + 1]) * config_.image_size / 2.0;
        ++mark_n[k];
      }
      if (fovea_marks.defined()) {
        // Window-normalised units -> pixels of the full frame (the window is cut 1:1): x (F / 2).
        auto fa = net_->last_fovea_keypoints().accessor<float, 3>();
        auto fm = fovea_marks.accessor<float, 2>();
        const auto bj = static_cast<int64_t>(j);
        if (std::isfinite(fm[bj][0])) {
          fovea_sum += std::hypot(fa[bj][0][0] - fm[bj][0], fa[bj][0][1] - fm[bj][1]) * config_.fovea_size / 2.0;
          ++fovea_n;
        }
      }
    }
    if (!plain.empty()) {
      auto sel = torch::tensor(plain);
      loss_sum += loss_of(logits.index_select(0, sel), targets.index_select(0, sel), sigma_bins_).item<double>() *
                  double(plain.size());
      loss_n += static_cast<long>(plain.size());
    }
  }
  r.val_loss = loss_n ? loss_sum / double(loss_n) : 0;
  r.translation_error_cm = count[kPlain] ? sum[kPlain] / double(count[kPlain]) : 0;
  r.grasp_error_cm = count[kGraspEvent] ? sum[kGraspEvent] / double(count[kGraspEvent]) : 0;
  r.place_error_cm = count[kPlaceEvent] ? sum[kPlaceEvent] / double(count[kPlaceEvent]) : 0;
  if (mark_n[0]) r.grasp_mark_error_px = mark_sum[0] / double(mark_n[0]);
  if (mark_n[1]) r.place_mark_error_px = mark_sum[1] / double(mark_n[1]);
  if (mark_n[2]) r.tcp_keypoint_error_px = mark_sum[2] / double(mark_n[2]);
  if (fovea_n) r.fovea_grasp_mark_error_px = fovea_sum / double(fovea_n);
  return r;
}

void Trainer::load_weights(const Checkpoint& ck) {
  auto mine = config_to_json(config_), theirs = config_to_json(ck.config);
  // Cameras compare within a tolerance (JSON round trips), the rest exactly.
  if (config_.fovea_size > 0 && ck.config.fovea_size > 0) {
    if (!same_camera(config_.fovea_camera, ck.config.fovea_camera))
      throw std::invalid_argument("--init: the checkpoint's fovea was trained with another camera than this dataset's");
    mine["fovea"].erase("camera");
    theirs["fovea"].erase("camera");
  }
  if (mine == theirs) {
    copy_weights(ck.net, net_);
    return;
  }
  // A network without depth grows into this one with it: the new input channel and the 3D keypoints'
  // columns start at zero, so training starts from exactly the checkpoint's function.
  // Likewise one without a fovea or a mark window into one with it (the new encoder starts fresh, its fc1
  // columns at zero), or several.
  auto grown = mine;
  const bool depth_added = config_.use_depth && !ck.config.use_depth;
  const bool fovea_added = config_.fovea_size > 0 && ck.config.fovea_size == 0;
  const bool mark_added = config_.mark_window_size > 0 && ck.config.mark_window_size == 0;
  if (mark_added) grown.erase("mark_window");
  if (depth_added) {
    grown.erase("use_depth");
    grown.erase("tan_half_fov");
  }
  if (fovea_added) grown.erase("fovea");
  if ((depth_added || fovea_added || mark_added) && grown == theirs) {
    grow_weights(ck.net, net_);
    return;
  }
  throw std::invalid_argument("--init: the checkpoint's network " + theirs.dump() + " differs from this one " + mine.dump());
}

Checkpoint Trainer::checkpoint() const {
  Checkpoint ck;
  ck.config = config_;
  ck.vocab = vocab_;
  ck.proprio = proprio_;
  ck.unnorm_key = data_.unnorm_key;
  ck.statistics_json = data_.statistics_json;
  for (const auto& e : data_.episodes)
    if (e.train) {
      ck.instruction = e.instruction;
      break;
    }
  ck.net = net_;
  return ck;
}

Checkpoint Trainer::snapshot() const { return clone_checkpoint(checkpoint()); }

}  // namespace spacevla::tinyvla
