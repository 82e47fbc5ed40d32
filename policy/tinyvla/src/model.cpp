#include "spacevla/tinyvla/model.hpp"

#include "spacevla/tinyvla/features.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace spacevla::tinyvla {
namespace nn = torch::nn;

namespace {
nn::Sequential conv_block(nn::Sequential seq, int in, int out, int kernel, int stride) {
  seq->push_back(nn::Conv2d(nn::Conv2dOptions(in, out, kernel).stride(stride).padding(kernel / 2)));
  seq->push_back(nn::GroupNorm(nn::GroupNormOptions(8, out)));
  seq->push_back(nn::ReLU());
  return seq;
}
// A window's encoder. In: RGB + the window's CoordConv channels. The fovea's: one stride-2 convolution,
// then full resolution: cells of 2 frame pixels (0.7 cm on the table), for the last centimetre. The
// mark window's (second_stride 2): cells of 4 frame pixels, at about a third of the multiply-adds: it is
// there to tell what the mark is on (a handle, a rim, which part), not to place the fingers.
nn::Sequential window_encoder(int second_stride) {
  nn::Sequential fe;
  fe = conv_block(fe, 5, kFoveaChannels1, 5, 2);
  fe = conv_block(fe, kFoveaChannels1, kFoveaChannels2, 3, second_stride);
  fe = conv_block(fe, kFoveaChannels2, kFoveaChannels2, 3, 1);
  return fe;
}

torch::Tensor window_coords(int64_t F) {
  const auto lin = torch::linspace(-1.0, 1.0, F);
  return torch::stack({lin.view({1, -1}).expand({F, F}), lin.view({-1, 1}).expand({F, F})}).unsqueeze(0).contiguous();
}
}  // namespace

TinyVlaNetImpl::TinyVlaNetImpl(const TinyVlaConfig& c) : config_(c) {
  if (c.image_size < 32 || c.image_size % 4 != 0)
    throw std::invalid_argument("tinyvla: image_size " + std::to_string(c.image_size) + " must be >= 32 and a multiple of 4");
  if (c.chunk < 1 || c.keypoints < 1 || c.vocab_size < 2 || c.mixture_components < 1)
    throw std::invalid_argument("tinyvla: chunk, keypoints, mixture_components must be >= 1 and vocab_size >= 2");
  if (c.use_depth && !(c.tan_half_fov_x > 0 && c.tan_half_fov_y > 0 && c.tan_half_fov_x < 10 && c.tan_half_fov_y < 10))
    throw std::invalid_argument("tinyvla: use_depth needs the camera's tan_half_fov_x / _y in (0, 10)");
  nn::Sequential enc;
  enc = conv_block(enc, c.use_depth ? 6 : 5, c.channels1, 5, 2);  // S/2 (RGB, CoordConv x / y, depth)
  enc = conv_block(enc, c.channels1, c.channels2, 3, 2);  // S/4
  enc = conv_block(enc, c.channels2, c.channels2, 3, 1);
  enc = conv_block(enc, c.channels2, c.channels3, 3, 1);
  encoder_ = register_module("encoder", enc);
  keypoint_conv_ = register_module("keypoint_conv", nn::Conv2d(nn::Conv2dOptions(c.channels3, c.keypoints, 1)));
  softmax_log_temperature_ =
      register_parameter("softmax_log_temperature", torch::full({1}, static_cast<float>(c.keypoint_log_temperature)));
  words_ = register_module("words", nn::Embedding(nn::EmbeddingOptions(c.vocab_size, c.word_dim).padding_idx(0)));
  const int proprio_features = c.use_proprio ? 64 : 0;
  if (c.use_proprio) proprio_fc_ = register_module("proprio_fc", nn::Linear(kProprioDims, proprio_features));
  if (!c.proprio_orientation) {
    if (!c.use_proprio) throw std::invalid_argument("tinyvla: proprio_orientation off needs use_proprio (nothing to withhold)");
    // A plain member, not a buffer: the weights file stays the same set of tensors either way.
    proprio_mask_ = torch::ones({1, kProprioDims});
    proprio_mask_.narrow(1, kProprioRotationFirst, kProprioRotationDims).zero_();
  }
  const int point_features = c.use_depth ? 3 * c.keypoints : 0;
  int fovea_features = 0;
  if (c.fovea_size > 0) {
    if (!c.use_proprio) throw std::invalid_argument("tinyvla: a fovea needs use_proprio (the TCP it is centred on)");
    if (c.fovea_size < 16 || c.fovea_size % 2 != 0 || c.fovea_keypoints < 1)
      throw std::invalid_argument("tinyvla: fovea_size " + std::to_string(c.fovea_size) +
                                  " must be >= 16 and even, fovea_keypoints >= 1");
    if (const std::string e = projection::check_camera(c.fovea_camera, "tinyvla: fovea_camera"); !e.empty())
      throw std::invalid_argument(e);
    fovea_encoder_ = register_module("fovea_encoder", window_encoder(1));
    fovea_keypoint_conv_ =
        register_module("fovea_keypoint_conv", nn::Conv2d(nn::Conv2dOptions(kFoveaChannels2, c.fovea_keypoints, 1)));
    fovea_coords_ = register_buffer("fovea_coords", window_coords(c.fovea_size));
    fovea_features = 2 * c.fovea_keypoints + kFoveaChannels2;
  }
  int mark_features = 0;
  if (c.mark_window_size > 0) {
    if (c.fovea_size <= 0) throw std::invalid_argument("tinyvla: a mark window needs a fovea (its camera and fallback)");
    if (c.mark_window_size < 16 || c.mark_window_size % 4 != 0 || c.mark_window_keypoints < 1)
      throw std::invalid_argument("tinyvla: mark_window_size " + std::to_string(c.mark_window_size) +
                                  " must be >= 16 and a multiple of 4, mark_window_keypoints >= 1");
    mark_encoder_ = register_module("mark_encoder", window_encoder(2));
    mark_keypoint_conv_ = register_module(
        "mark_keypoint_conv", nn::Conv2d(nn::Conv2dOptions(kFoveaChannels2, c.mark_window_keypoints, 1)));
    mark_coords_ = register_buffer("mark_coords", window_coords(c.mark_window_size));
    mark_features = 2 * c.mark_window_keypoints + kFoveaChannels2;
  }
  // fc1's inputs, in this order (grow_weights appends columns): keypoints, pooled, text, proprio,
  // depth points, fovea, mark window.
  fc1_ = register_module("fc1", nn::Linear(2 * c.keypoints + c.channels3 + proprio_features + c.word_dim +
                                               point_features + fovea_features + mark_features,
                                           c.hidden));
  fc2_ = register_module("fc2", nn::Linear(c.hidden, c.hidden));
  to_mixture_ = register_module("to_mixture", nn::Linear(c.hidden, c.chunk * kActionDims * c.mixture_components * 3));
  // Components start at tanh(-1 .. 1) x kMeanRange: spread, so they do not all learn the same mode.
  mean_offsets_ = register_buffer(
      "mean_offsets", c.mixture_components > 1 ? torch::linspace(-1.0, 1.0, c.mixture_components) : torch::zeros({1}));
  const auto lin = torch::linspace(-1.0, 1.0, c.image_size);
  coords_ = register_buffer("coords", torch::stack({lin.view({1, -1}).expand({c.image_size, c.image_size}),
                                                    lin.view({-1, 1}).expand({c.image_size, c.image_size})})
                                          .unsqueeze(0)
                                          .contiguous());
  if (c.use_depth) {
    // Pixel centres in image-normalised units (keypoint_xy_of_pixel) times tan(half fov): with the
    // principal point at the image centre, x_cam / z = that, exactly, at any input size.
    const auto centres = keypoint_cell_centres(c.image_size);
    const int64_t S = c.image_size;
    rays_ = register_buffer("rays", torch::stack({(centres * c.tan_half_fov_x).view({1, -1}).expand({S, S}),
                                                  (centres * c.tan_half_fov_y).view({-1, 1}).expand({S, S})})
                                        .unsqueeze(0)
                                        .contiguous());
  }
}

namespace {
// Spatial softmax: maps (B, K, H, W) -> log-attention (same shape) and expected positions kx, ky (B, K).
torch::Tensor spatial_softmax(const torch::Tensor& maps, torch::Tensor* kx, torch::Tensor* ky) {
  const int64_t B = maps.size(0), K = maps.size(1), H = maps.size(2), W = maps.size(3);
  auto log_attention = torch::log_softmax(maps.view({B, K, H * W}), -1).view({B, K, H, W});
  auto attention = log_attention.exp();
  *kx = (attention.sum(2) * keypoint_cell_centres(W)).sum(-1);
  *ky = (attention.sum(3) * keypoint_cell_centres(H)).sum(-1);
  return log_attention;
}
}  // namespace

torch::Tensor TinyVlaNetImpl::forward(const torch::Tensor& images, const torch::Tensor& depth_m,
                                      const torch::Tensor& fovea, const torch::Tensor& mark_window,
                                      const torch::Tensor& proprio, const torch::Tensor& words,
                                      torch::Tensor* keypoint_log_maps, torch::Tensor* fovea_log_maps) {
  // Depth enters the convolutions standardised around the tabletop's range (~0.6 .. 1.4 m away) and
  // the MLP as points scaled to ~unit range: kDepthCentreM +- kDepthScaleM.
  constexpr double kDepthCentreM = 1.0, kDepthScaleM = 0.25;
  // Mixture means live on [-kMeanRange, kMeanRange] so the outermost bins (saturated actions: the
  // expert's full steps are exactly q01 / q99) are reached with finite activations.
  constexpr double kMeanRange = 1.1;
  // Widths in normalised action units: from a third of a bin (2 / 255) up; ~9 bins at initialisation.
  constexpr double kMinSigma = 0.0026, kSigmaScale = 0.1;
  const int64_t B = images.size(0);
  const int64_t S = config_.image_size;
  std::vector<torch::Tensor> inputs{images, coords_.expand({B, 2, S, S})};
  if (config_.use_depth) {
    if (!depth_m.defined() || depth_m.dim() != 4 || depth_m.size(0) != B || depth_m.size(1) != 1 ||
        depth_m.size(2) != S || depth_m.size(3) != S)
      throw std::invalid_argument("tinyvla: this network takes depth, (B, 1, " + std::to_string(S) + ", " +
                                  std::to_string(S) + ") metres");
    inputs.push_back(((depth_m - kDepthCentreM) / kDepthScaleM).clamp(-4.0, 8.0));
  }
  auto x = torch::cat(inputs, 1);
  auto features = encoder_->forward(x);  // (B, C, H, W)
  const int64_t H = features.size(2), W = features.size(3);
  auto maps = keypoint_conv_->forward(features) * torch::exp(softmax_log_temperature_);
  torch::Tensor kx, ky;  // (B, K)
  auto log_attention = spatial_softmax(maps, &kx, &ky);
  if (keypoint_log_maps) *keypoint_log_maps = log_attention;
  auto attention = log_attention.exp();
  keypoints_xy_ = torch::stack({kx, ky}, -1).detach();
  auto pooled = features.mean({2, 3});
  // Instruction: the mean of its word embeddings (padding excluded).
  auto mask = (words > 0).to(torch::kFloat).unsqueeze(-1);
  auto text = (words_->forward(words) * mask).sum(1) / mask.sum(1).clamp_min(1.0);
  std::vector<torch::Tensor> parts{kx, ky, pooled, text};
  if (config_.use_proprio)
    parts.push_back(torch::relu(proprio_fc_->forward(config_.proprio_orientation ? proprio : proprio * proprio_mask_)));
  if (config_.use_depth) {
    // Each feature cell's point: its centre ray times its nearest depth. The nearest, not the mean:
    // a cell on a mug's handle or a pan's rim also covers the table behind it, and a mean would put
    // the point between the two; the foreground is what the mark and the fingers are drawn on.
    const std::vector<int64_t> cell{S / H, S / W};
    auto cell_depth = -torch::max_pool2d(-depth_m, cell);                                      // (B, 1, H, W)
    auto cell_rays = torch::avg_pool2d(rays_, cell).expand({B, 2, H, W});
    auto cells = torch::cat({cell_rays * cell_depth, cell_depth}, 1).view({B, 3, H * W});      // (B, 3, HW)
    auto p3 = torch::bmm(attention.view({B, config_.keypoints, H * W}), cells.transpose(1, 2));  // (B, K, 3)
    points_cam_ = p3.detach();
    const auto centre = torch::tensor({0.0f, 0.0f, static_cast<float>(kDepthCentreM)}).view({1, 1, 3});
    parts.push_back(((p3 - centre) / kDepthScaleM).flatten(1));
  }
  if (config_.fovea_size > 0) {
    const int64_t F = config_.fovea_size;
    if (!fovea.defined() || fovea.dim() != 4 || fovea.size(0) != B || fovea.size(1) != 3 || fovea.size(2) != F ||
        fovea.size(3) != F)
      throw std::invalid_argument("tinyvla: this network takes a fovea, (B, 3, " + std::to_string(F) + ", " +
                                  std::to_string(F) + ") in [0, 1]");
    auto ff = fovea_encoder_->forward(torch::cat({fovea, fovea_coords_.expand({B, 2, F, F})}, 1));
    torch::Tensor fx, fy;
    auto flog = spatial_softmax(fovea_keypoint_conv_->forward(ff), &fx, &fy);
    if (fovea_log_maps) *fovea_log_maps = flog;
    fovea_keypoints_xy_ = torch::stack({fx, fy}, -1).detach();
    parts.insert(parts.end(), {fx, fy, ff.mean({2, 3})});
  }
  if (config_.mark_window_size > 0) {
    const int64_t M = config_.mark_window_size;
    if (!mark_window.defined() || mark_window.dim() != 4 || mark_window.size(0) != B || mark_window.size(1) != 3 ||
        mark_window.size(2) != M || mark_window.size(3) != M)
      throw std::invalid_argument("tinyvla: this network takes a mark window, (B, 3, " + std::to_string(M) + ", " +
                                  std::to_string(M) + ") in [0, 1]");
    auto mf = mark_encoder_->forward(torch::cat({mark_window, mark_coords_.expand({B, 2, M, M})}, 1));
    torch::Tensor mx, my;
    spatial_softmax(mark_keypoint_conv_->forward(mf), &mx, &my);
    parts.insert(parts.end(), {mx, my, mf.mean({2, 3})});
  }
  auto h = torch::relu(fc1_->forward(torch::cat(parts, 1)));
  h = torch::relu(fc2_->forward(h));
  const int64_t slots = config_.chunk * kActionDims, M = config_.mixture_components;
  auto raw = to_mixture_->forward(h).view({B, slots, M, 3});
  auto log_weight = torch::log_softmax(raw.select(-1, 0), -1);                       // (B, slots, M)
  auto mean = kMeanRange * torch::tanh(raw.select(-1, 1) + mean_offsets_);            // (B, slots, M)
  auto sigma = kMinSigma + kSigmaScale * torch::nn::functional::softplus(raw.select(-1, 2));
  static const torch::Tensor centres = bin_centres();
  auto z = (centres.view({1, 1, 1, kBinCentres}) - mean.unsqueeze(-1)) / sigma.unsqueeze(-1);  // (B, slots, M, 255)
  auto component = (log_weight - torch::log(sigma)).unsqueeze(-1) - 0.5 * z * z;
  auto logits = torch::log_softmax(torch::logsumexp(component, 2), -1);  // (B, slots, 255)
  return logits.view({B, config_.chunk, kActionDims, kBinCentres});
}

torch::Tensor keypoint_cell_centres(int64_t cells) {
  return (torch::arange(cells, torch::kFloat) + 0.5) * (2.0 / double(cells)) - 1.0;
}

torch::Tensor bin_centres() {
  // Edges linspace(-1, 1, 256); centre i = (edge i + edge i+1) / 2.
  const auto edges = torch::linspace(-1.0, 1.0, kBinCentres + 1, torch::kDouble);
  return ((edges.slice(0, 0, kBinCentres) + edges.slice(0, 1, kBinCentres + 1)) / 2).to(torch::kFloat);
}

torch::Tensor decode_expectation(const torch::Tensor& logits) {
  static const torch::Tensor centres = bin_centres();
  return (torch::softmax(logits, -1) * centres).sum(-1);
}

torch::Tensor gaussian_bin_targets(const torch::Tensor& values, double sigma_bins) {
  static const torch::Tensor centres = bin_centres();
  const auto v = values.clamp(-1.0, 1.0).unsqueeze(-1);
  if (sigma_bins <= 0) {
    const auto nearest = (v - centres).abs().argmin(-1);
    return torch::one_hot(nearest, kBinCentres).to(torch::kFloat);
  }
  const double sigma = sigma_bins * 2.0 / kBinCentres;
  auto w = torch::exp(-(v - centres).pow(2) / (2 * sigma * sigma));
  return w / w.sum(-1, true);
}

}  // namespace spacevla::tinyvla
