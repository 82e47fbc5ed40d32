// What tinyvla sees, computed one way for training and for acting (so the two cannot drift apart):
//   * the frame: RGB8, area-averaged (cv::INTER_AREA) from any size to image_size² — averaging keeps a
//     few-pixel mark as a fainter blob instead of dropping it, which nearest or bilinear sampling can;
//   * proprioception, kProprioDims floats: p_world_tcp (m, 3), the x and y columns of R_world_tcp (6),
//     gripper opening [0 closed, 1 open], task stage (0 PRE_GRASP, 1 POST_GRASP); standardised with the
//     training split's mean / std (ProprioNormalizer, stored with the weights).
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <array>
#include <nlohmann/json_fwd.hpp>

#include "spacevla/policy/policy_input.hpp"
#include "spacevla/tinyvla/model.hpp"

namespace spacevla::tinyvla {

using Proprio = std::array<float, kProprioDims>;

// `rgb` (any size) -> `out` image_size x image_size RGB8. Reuses out's buffer.
void downsample_frame(const cv::Mat3b& rgb, int image_size, cv::Mat3b* out);

Proprio proprio_features(const Eigen::Isometry3d& T_world_tcp, double gripper_opening, policy::TaskStage stage);

struct ProprioNormalizer {
  Proprio mean{}, std{};  // std floored (kMinStd) so a constant feature does not blow up
  static constexpr float kMinStd = 1e-3f;
  Proprio apply(const Proprio& raw) const;
  nlohmann::json to_json() const;
  static ProprioNormalizer from_json(const nlohmann::json& j);  // throws std::invalid_argument naming the field
};

}  // namespace spacevla::tinyvla
