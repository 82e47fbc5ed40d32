#include "spacevla/tinyvla/features.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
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

void downsample_depth(const cv::Mat1f& depth_m, int image_size, DepthMm* out) {
  if (depth_m.empty()) throw std::invalid_argument("tinyvla: empty depth frame");
  // Called every control step (TinyVlaPolicy::predict): the float buffers are kept per thread, so
  // after the first frame of a size nothing is allocated.
  thread_local cv::Mat1f filled, small;
  filled.create(depth_m.size());
  for (int r = 0; r < depth_m.rows; ++r) {
    const float* in = depth_m.ptr<float>(r);
    float* o = filled.ptr<float>(r);
    for (int c = 0; c < depth_m.cols; ++c) o[c] = (in[c] > 0.0f && in[c] < kFarDepthM) ? in[c] : kFarDepthM;
  }
  const bool same_size = filled.cols == image_size && filled.rows == image_size;
  if (!same_size) cv::resize(filled, small, cv::Size(image_size, image_size), 0, 0, cv::INTER_AREA);
  (same_size ? filled : small).convertTo(*out, CV_16U, 1000.0);  // rounds and saturates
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

KeypointTargets no_keypoint_targets() {
  KeypointTargets t;
  t.fill(std::numeric_limits<float>::quiet_NaN());
  return t;
}

namespace {
void set_target(KeypointTargets* targets, int index, double u_px, double v_px, int width, int height) {
  const double x = keypoint_xy_of_pixel(u_px, width), y = keypoint_xy_of_pixel(v_px, height);
  if (!std::isfinite(x) || !std::isfinite(y) || std::abs(x) > 1.0 || std::abs(y) > 1.0) return;  // off-image
  (*targets)[2 * static_cast<std::size_t>(index)] = static_cast<float>(x);
  (*targets)[2 * static_cast<std::size_t>(index) + 1] = static_cast<float>(y);
}
}  // namespace

void set_tcp(KeypointTargets* targets, const projection::Camera& camera, const Eigen::Vector3d& p_world_tcp) {
  Eigen::Vector2d uv;
  if (!camera.project_world(p_world_tcp, &uv)) return;  // behind the camera
  set_target(targets, 2, uv.x(), uv.y(), camera.intrinsics.width, camera.intrinsics.height);
}

void set_mark(KeypointTargets* targets, bool grasp, double centre_u_px, double centre_v_px, int visible_pixels, int width,
              int height) {
  if (visible_pixels <= 0 || width <= 0 || height <= 0) return;
  // A centre off-image (only an edge of the mark drawn) is no target either.
  set_target(targets, grasp ? 0 : 1, centre_u_px, centre_v_px, width, height);
}

}  // namespace spacevla::tinyvla
