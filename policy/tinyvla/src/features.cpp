#include "spacevla/tinyvla/features.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace spacevla::tinyvla {

void downsample_frame(const cv::Mat3b& rgb, int image_size, cv::Mat3b* out) {
  if (rgb.empty()) throw std::invalid_argument("tinyvla: empty frame");
  if (rgb.cols == image_size && rgb.rows == image_size) {
    rgb.copyTo(*out);
    return;
  }
  cv::resize(rgb, *out, cv::Size(image_size, image_size), 0, 0, cv::INTER_AREA);
}

Proprio proprio_features(const Eigen::Isometry3d& T_world_tcp, double gripper_opening, policy::TaskStage stage) {
  const Eigen::Vector3d p = T_world_tcp.translation();
  const Eigen::Matrix3d R = T_world_tcp.linear();
  Proprio f{};
  for (int i = 0; i < 3; ++i) {
    f[i] = static_cast<float>(p[i]);
    f[3 + i] = static_cast<float>(R(i, 0));
    f[6 + i] = static_cast<float>(R(i, 1));
  }
  f[9] = static_cast<float>(std::clamp(gripper_opening, 0.0, 1.0));
  f[10] = stage == policy::TaskStage::kPostGrasp ? 1.0f : 0.0f;
  return f;
}

Proprio ProprioNormalizer::apply(const Proprio& raw) const {
  Proprio out{};
  for (int i = 0; i < kProprioDims; ++i) out[i] = (raw[i] - mean[i]) / std::max(std[i], kMinStd);
  return out;
}

nlohmann::json ProprioNormalizer::to_json() const {
  return {{"mean", std::vector<float>(mean.begin(), mean.end())}, {"std", std::vector<float>(std.begin(), std.end())}};
}

ProprioNormalizer ProprioNormalizer::from_json(const nlohmann::json& j) {
  ProprioNormalizer n;
  for (const char* key : {"mean", "std"}) {
    if (!j.contains(key) || !j[key].is_array() || j[key].size() != kProprioDims)
      throw std::invalid_argument(std::string("proprio.") + key + ": expected " + std::to_string(kProprioDims) +
                                  " numbers");
  }
  for (int i = 0; i < kProprioDims; ++i) {
    n.mean[i] = j["mean"][i].get<float>();
    n.std[i] = j["std"][i].get<float>();
    if (!std::isfinite(n.mean[i]) || !std::isfinite(n.std[i]))
      throw std::invalid_argument("proprio: entry " + std::to_string(i) + " is not finite");
  }
  return n;
}

}  // namespace spacevla::tinyvla
