#include "spacevla/projection/overlay.hpp"

#include <algorithm>
#include <stdexcept>

namespace spacevla::projection {

void composite(const AnchorMask& mask, const cv::Vec3b& colour, double alpha, cv::Mat3b* rgb) {
  if (mask.pixel_count == 0) return;
  const cv::Rect box = mask.bbox & cv::Rect(0, 0, rgb->cols, rgb->rows);
  // 8-bit fixed point: out = (in * (256 - a) + colour * a) >> 8.
  const int a = std::clamp(static_cast<int>(alpha * 256.0 + 0.5), 0, 256);
  const int ca[3] = {colour[0] * a, colour[1] * a, colour[2] * a};
  for (int v = box.y; v < box.y + box.height; ++v) {
    const uint8_t* m = mask.roi_mask.ptr<uint8_t>(v - mask.roi.y) - mask.roi.x;
    cv::Vec3b* px = rgb->ptr<cv::Vec3b>(v);
    for (int u = box.x; u < box.x + box.width; ++u) {
      if (!m[u]) continue;
      for (int k = 0; k < 3; ++k) px[u][k] = static_cast<uint8_t>((px[u][k] * (256 - a) + ca[k] + 128) >> 8);
    }
  }
}

void rle_encode(const AnchorMask& mask, std::vector<uint32_t>* runs) {
  runs->clear();
  if (mask.pixel_count == 0) return;
  const cv::Rect& b = mask.bbox;
  bool current = false;
  uint32_t length = 0;
  for (int v = b.y; v < b.y + b.height; ++v) {
    const uint8_t* m = mask.roi_mask.ptr<uint8_t>(v - mask.roi.y) - mask.roi.x;
    for (int u = b.x; u < b.x + b.width; ++u) {
      const bool on = m[u] != 0;
      if (on != current) {
        runs->push_back(length);
        current = on;
        length = 0;
      }
      ++length;
    }
  }
  runs->push_back(length);
}

cv::Mat1b rle_decode(const cv::Rect& bbox, const std::vector<uint32_t>& runs) {
  cv::Mat1b out(bbox.height, bbox.width, uint8_t{0});
  const uint64_t area = static_cast<uint64_t>(bbox.area());
  uint64_t pos = 0;
  bool on = false;
  for (uint32_t run : runs) {
    if (pos + run > area) throw std::invalid_argument("rle_runs cover more pixels than the bbox");
    if (on) std::fill_n(out.data + pos, run, uint8_t{255});
    pos += run;
    on = !on;
  }
  if (pos != area) throw std::invalid_argument("rle_runs do not cover the bbox");
  return out;
}

}  // namespace spacevla::projection
