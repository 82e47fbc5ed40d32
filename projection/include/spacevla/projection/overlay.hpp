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

// How the hidden part of an anchor's footprint (anchor_mask.hpp) is drawn.
//   kGhost  distinguishably: a diagonal hatch at the anchor's alpha over a faint fill (kGhostFill of
//           alpha), ringed by an outline at the full alpha where the hidden part borders neither
//           hidden nor visible pixels. The user's intent always reaches the image, and a policy (or a
//           person) can still tell "behind something" from "seen".
//   kHide   not drawn (only what the camera sees directly is marked).
//   kSolid  drawn exactly like the visible part (the paper's image-space marks, always drawn).
enum class HiddenPolicy { kGhost, kHide, kSolid };

// Ghost geometry: stripes along u + v, kGhostHatchPeriod pixels apart, kGhostHatchWidth wide.
inline constexpr int kGhostHatchPeriod = 4;
inline constexpr int kGhostHatchWidth = 2;
inline constexpr double kGhostFill = 0.25;

struct OverlayStyle {
  cv::Vec3b grasp_rgb{0, 255, 0};  // docs/DESIGN.md §4 colours
  cv::Vec3b place_rgb{0, 0, 255};
  double alpha = 0.5;              // weight of the anchor colour, (0, 1]
  HiddenPolicy hidden = HiddenPolicy::kGhost;
};

// rgb = (1 - alpha) * rgb + alpha * colour on the mask's visible pixels, and on its hidden pixels as
// `hidden` says; no other pixel is touched.
void composite(const AnchorMask& mask, const cv::Vec3b& colour, double alpha, HiddenPolicy hidden, cv::Mat3b* rgb);
inline void composite(const AnchorMask& mask, const cv::Vec3b& colour, double alpha, cv::Mat3b* rgb) {
  composite(mask, colour, alpha, HiddenPolicy::kGhost, rgb);
}

// Run-length code over the tight bbox of the pixels labelled `label` (kMaskVisible: bbox, kMaskHidden:
// hidden_bbox), row-major: alternating off/on run lengths, starting with an off run (possibly 0).
// Empty when no pixel has the label.
void rle_encode(const AnchorMask& mask, std::vector<uint32_t>* runs, uint8_t label = kMaskVisible);
// Inverse of rle_encode into a bbox-sized mask (255 = on). Throws std::invalid_argument when the runs
// do not add up to the bbox area.
cv::Mat1b rle_decode(const cv::Rect& bbox, const std::vector<uint32_t>& runs);

}  // namespace spacevla::projection
