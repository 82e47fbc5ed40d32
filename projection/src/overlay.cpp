#include "spacevla/projection/overlay.hpp"

#include <algorithm>
#include <stdexcept>

namespace spacevla::projection {

namespace {

// 8-bit fixed point blend: out = (in * (256 - a) + colour * a) >> 8, a in [0, 256].
inline void blend(cv::Vec3b* px, const cv::Vec3b& colour, int a) {
  for (int k = 0; k < 3; ++k) (*px)[k] = static_cast<uint8_t>(((*px)[k] * (256 - a) + colour[k] * a + 128) >> 8);
}

}  // namespace

void composite(const AnchorMask& mask, const cv::Vec3b& colour, double alpha, HiddenPolicy hidden, cv::Mat3b* rgb) {
  const bool draw_hidden = hidden != HiddenPolicy::kHide && mask.hidden_pixel_count > 0;
  if (mask.pixel_count == 0 && !draw_hidden) return;
  const cv::Rect drawn = !draw_hidden ? mask.bbox : mask.pixel_count == 0 ? mask.hidden_bbox : (mask.bbox | mask.hidden_bbox);
  const cv::Rect box = drawn & cv::Rect(0, 0, rgb->cols, rgb->rows);
  const int a = std::clamp(static_cast<int>(alpha * 256.0 + 0.5), 0, 256);
  const int a_fill = std::clamp(static_cast<int>(alpha * kGhostFill * 256.0 + 0.5), 0, 256);
  // Label at image (u, v), kMaskOff outside the traced region.
  auto label = [&mask](int u, int v) {
    return mask.roi.contains(cv::Point(u, v)) ? mask.roi_mask(v - mask.roi.y, u - mask.roi.x) : kMaskOff;
  };
  for (int v = box.y; v < box.y + box.height; ++v) {
    const uint8_t* m = mask.roi_mask.ptr<uint8_t>(v - mask.roi.y) - mask.roi.x;
    cv::Vec3b* px = rgb->ptr<cv::Vec3b>(v);
    for (int u = box.x; u < box.x + box.width; ++u) {
      if (m[u] == kMaskVisible) {
        blend(&px[u], colour, a);
      } else if (m[u] == kMaskHidden && draw_hidden) {
        if (hidden == HiddenPolicy::kSolid) {
          blend(&px[u], colour, a);
          continue;
        }
        const bool outline = label(u - 1, v) == kMaskOff || label(u + 1, v) == kMaskOff ||
                             label(u, v - 1) == kMaskOff || label(u, v + 1) == kMaskOff;
        const bool stripe = (u + v) % kGhostHatchPeriod < kGhostHatchWidth;
        blend(&px[u], colour, outline || stripe ? a : a_fill);
      }
    }
  }
}

void rle_encode(const AnchorMask& mask, std::vector<uint32_t>* runs, uint8_t label) {
  runs->clear();
  const bool visible = label == kMaskVisible;
  if ((visible ? mask.pixel_count : mask.hidden_pixel_count) == 0) return;
  const cv::Rect& b = visible ? mask.bbox : mask.hidden_bbox;
  bool current = false;
  uint32_t length = 0;
  for (int v = b.y; v < b.y + b.height; ++v) {
    const uint8_t* m = mask.roi_mask.ptr<uint8_t>(v - mask.roi.y) - mask.roi.x;
    for (int u = b.x; u < b.x + b.width; ++u) {
      const bool on = m[u] == label;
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
