#include "spacevla/tinyvla/tensors.hpp"

#include <algorithm>
#include <stdexcept>

namespace spacevla::tinyvla {

void put_image(const cv::Mat3b& image, int64_t b, torch::Tensor& batch_u8, int dx, int dy) {
  const int S = image.rows;
  if (image.cols != S || batch_u8.size(2) != S || batch_u8.size(3) != S)
    throw std::invalid_argument("tinyvla: image size does not match the batch");
  uint8_t* dst = batch_u8.data_ptr<uint8_t>() + b * 3 * S * S;
  for (int y = 0; y < S; ++y) {
    const int sy = std::clamp(y - dy, 0, S - 1);
    const cv::Vec3b* row = image.ptr<cv::Vec3b>(sy);
    for (int x = 0; x < S; ++x) {
      const cv::Vec3b& px = row[std::clamp(x - dx, 0, S - 1)];
      dst[(0 * S + y) * S + x] = px[0];
      dst[(1 * S + y) * S + x] = px[1];
      dst[(2 * S + y) * S + x] = px[2];
    }
  }
}

void put_depth(const DepthMm& depth, int64_t b, torch::Tensor& batch_m, int dx, int dy) {
  const int S = depth.rows;
  if (depth.cols != S || batch_m.size(1) != 1 || batch_m.size(2) != S || batch_m.size(3) != S)
    throw std::invalid_argument("tinyvla: depth size does not match the batch");
  float* dst = batch_m.data_ptr<float>() + b * S * S;
  for (int y = 0; y < S; ++y) {
    const uint16_t* row = depth.ptr<uint16_t>(std::clamp(y - dy, 0, S - 1));
    for (int x = 0; x < S; ++x) dst[y * S + x] = 1e-3f * float(row[std::clamp(x - dx, 0, S - 1)]);
  }
}

}  // namespace spacevla::tinyvla
