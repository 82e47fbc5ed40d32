// cv::Mat / feature arrays -> the network's input tensors, one way for training and acting.
#pragma once

#include <opencv2/core.hpp>
#include <torch/torch.h>

#include <vector>

#include "spacevla/tinyvla/features.hpp"

namespace spacevla::tinyvla {

// Copies `image` (S x S RGB8) into row b of a uint8 (B, 3, S, S) tensor, optionally shifted by
// (dx, dy) pixels with the border replicated (random-shift augmentation).
void put_image(const cv::Mat3b& image, int64_t b, torch::Tensor& batch_u8, int dx = 0, int dy = 0);
// Copies `depth` (S x S millimetres, features.hpp) into row b of a float (B, 1, S, S) tensor in metres,
// shifted like put_image (the same dx, dy keep depth and colour registered).
void put_depth(const DepthMm& depth, int64_t b, torch::Tensor& batch_m, int dx = 0, int dy = 0);
// uint8 (B, 3, S, S) -> float in [0, 1].
inline torch::Tensor to_float_image(const torch::Tensor& u8) { return u8.to(torch::kFloat).div_(255.0); }

}  // namespace spacevla::tinyvla
