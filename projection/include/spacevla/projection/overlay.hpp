// Alpha compositing of anchor masks onto RGB8 frames, and the compact mask encodings.
//
// Frames are cv::Mat3b holding R, G, B in channel order 0, 1, 2 (docs/DESIGN.md §4), NOT OpenCV's usual
// BGR: convert only at file boundaries (image_io.hpp).
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "spacevla/projection/anchor_mask.hpp"

namespace spacevla::projection {

struct OverlayStyle {
  cv::Vec3b grasp_rgb{0, 255, 0};  // docs/DESIGN.md §4 colours
  cv::Vec3b place_rgb{0, 0, 255};
  double alpha = 0.5;              // weight of the anchor colour, (0, 1]
};

// rgb = (1 - alpha) * rgb + alpha * colour on the mask's on pixels; no other pixel is touched.
void composite(const AnchorMask& mask, const cv::Vec3b& colour, double alpha, cv::Mat3b* rgb);

// Run-length code over the mask's tight bbox, row-major: alternating off/on run lengths, starting
// with an off run (possibly 0). Empty for an empty mask.
void rle_encode(const AnchorMask& mask, std::vector<uint32_t>* runs);
// Inverse of rle_encode into a bbox-sized mask (255 = on). Throws std::invalid_argument when the runs
// do not add up to the bbox area.
cv::Mat1b rle_decode(const cv::Rect& bbox, const std::vector<uint32_t>& runs);

}  // namespace spacevla::projection
