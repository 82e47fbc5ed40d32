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

namespace {
cv::Point window_origin_at(const projection::Camera& camera, Eigen::Vector2d uv, int size, int margin) {
  if (!uv.allFinite()) uv = Eigen::Vector2d(0.5 * (camera.intrinsics.width - 1), 0.5 * (camera.intrinsics.height - 1));
  // Far outside the frame the window would only repeat the border: keep it touching the frame.
  const double lim = 1e6;
  const int u = static_cast<int>(std::lround(std::clamp(uv.x(), -lim, lim)));
  const int v = static_cast<int>(std::lround(std::clamp(uv.y(), -lim, lim)));
  const int half = size / 2;
  const int ox = std::clamp(u - half, -size + 1, camera.intrinsics.width - 1) - margin;
  const int oy = std::clamp(v - half, -size + 1, camera.intrinsics.height - 1) - margin;
  return {ox, oy};
}
}  // namespace

cv::Point fovea_origin(const projection::Camera& camera, const Eigen::Vector3d& p_world_tcp, int size, int margin) {
  Eigen::Vector2d uv;
  if (!camera.project_world(p_world_tcp, &uv)) uv.setConstant(std::nan(""));  // behind: the frame's centre
  return window_origin_at(camera, uv, size, margin);
}

bool grasp_mark_centre_px(const cv::Mat3b& rgb, Eigen::Vector2d* centre_uv_px) {
  if (rgb.empty()) throw std::invalid_argument("tinyvla: empty frame");
  // Called every control step: one pass, no allocation.
  long n = 0;
  double su = 0, sv = 0;
  for (int v = 0; v < rgb.rows; ++v) {
    const cv::Vec3b* row = rgb.ptr<cv::Vec3b>(v);
    for (int u = 0; u < rgb.cols; ++u) {
      const int g = row[u][1];
      if (g - std::max<int>(row[u][0], row[u][2]) >= kGraspMarkGreenExcess) {
        ++n;
        su += u;
        sv += v;
      }
    }
  }
  if (n < kGraspMarkMinPixels) return false;
  *centre_uv_px = Eigen::Vector2d(su / double(n), sv / double(n));
  return true;
}

cv::Point mark_window_origin(const projection::Camera& camera, const cv::Mat3b& rgb_marked,
                             const Eigen::Vector3d& p_world_tcp, int size, int margin, bool* on_mark) {
  Eigen::Vector2d uv;
  const bool found = grasp_mark_centre_px(rgb_marked, &uv);
  if (on_mark) *on_mark = found;
  return found ? window_origin_at(camera, uv, size, margin) : fovea_origin(camera, p_world_tcp, size, margin);
}

void cut_window(const cv::Mat3b& frame, cv::Point origin, int side, cv::Mat3b* out) {
  if (frame.empty()) throw std::invalid_argument("tinyvla: empty frame");
  out->create(side, side);
  for (int y = 0; y < side; ++y) {
    const cv::Vec3b* row = frame.ptr<cv::Vec3b>(std::clamp(origin.y + y, 0, frame.rows - 1));
    cv::Vec3b* o = out->ptr<cv::Vec3b>(y);
    for (int x = 0; x < side; ++x) o[x] = row[std::clamp(origin.x + x, 0, frame.cols - 1)];
  }
}

std::array<float, 2> window_target(float x, float y, int width, int height, cv::Point origin, int side) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  if (!std::isfinite(x) || !std::isfinite(y)) return {nan, nan};
  // Frame-normalised -> frame pixels (inverse of keypoint_xy_of_pixel) -> window pixels -> normalised.
  const double u = (x + 1.0) * width / 2.0 - 0.5 - origin.x, v = (y + 1.0) * height / 2.0 - 0.5 - origin.y;
  const double wx = keypoint_xy_of_pixel(u, side), wy = keypoint_xy_of_pixel(v, side);
  if (std::abs(wx) > 1.0 || std::abs(wy) > 1.0) return {nan, nan};
  return {static_cast<float>(wx), static_cast<float>(wy)};
}

bool same_camera(const projection::Camera& a, const projection::Camera& b) {
  const auto& i = a.intrinsics;
  const auto& j = b.intrinsics;
  return i.width == j.width && i.height == j.height && std::abs(i.fx - j.fx) < 1e-6 && std::abs(i.fy - j.fy) < 1e-6 &&
         std::abs(i.cx - j.cx) < 1e-6 && std::abs(i.cy - j.cy) < 1e-6 &&
         (a.T_world_cam.translation() - b.T_world_cam.translation()).norm() < 1e-6 &&
         (a.T_world_cam.linear() - b.T_world_cam.linear()).norm() < 1e-6;
}

nlohmann::json camera_to_json(const projection::Camera& c) {
  const Eigen::Quaterniond q(c.T_world_cam.linear());
  const Eigen::Vector3d p = c.T_world_cam.translation();
  return {{"intrinsics",
           {{"width", c.intrinsics.width}, {"height", c.intrinsics.height}, {"fx", c.intrinsics.fx},
            {"fy", c.intrinsics.fy}, {"cx", c.intrinsics.cx}, {"cy", c.intrinsics.cy}}},
          {"distortion",
           {{"k1", c.distortion.k1}, {"k2", c.distortion.k2}, {"p1", c.distortion.p1}, {"p2", c.distortion.p2},
            {"k3", c.distortion.k3}}},
          {"T_world_cam", {{"p", {p.x(), p.y(), p.z()}}, {"q_wxyz", {q.w(), q.x(), q.y(), q.z()}}}}};
}

projection::Camera camera_from_json(const nlohmann::json& j, const std::string& where) {
  projection::Camera camera;
  try {
    const auto& k = j.at("intrinsics");
    camera.intrinsics = {k.at("width").get<int>(), k.at("height").get<int>(), k.at("fx").get<double>(),
                         k.at("fy").get<double>(), k.at("cx").get<double>(), k.at("cy").get<double>()};
    if (j.contains("distortion")) {
      const auto& d = j["distortion"];
      camera.distortion = {d.at("k1").get<double>(), d.at("k2").get<double>(), d.at("p1").get<double>(),
                           d.at("p2").get<double>(), d.at("k3").get<double>()};
    }
    const auto& T = j.at("T_world_cam");
    if (T.at("p").size() != 3 || T.at("q_wxyz").size() != 4)
      throw std::invalid_argument(where + ".T_world_cam: expected {\"p\": [3], \"q_wxyz\": [4]}");
    const Eigen::Quaterniond q(T["q_wxyz"][0].get<double>(), T["q_wxyz"][1].get<double>(),
                               T["q_wxyz"][2].get<double>(), T["q_wxyz"][3].get<double>());
    if (!std::isfinite(q.norm()) || q.norm() < 0.5)
      throw std::invalid_argument(where + ".T_world_cam.q_wxyz: not a unit quaternion");
    camera.T_world_cam.linear() = q.normalized().toRotationMatrix();
    camera.T_world_cam.translation() =
        Eigen::Vector3d(T["p"][0].get<double>(), T["p"][1].get<double>(), T["p"][2].get<double>());
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(where + ": " + e.what());
  }
  if (const std::string e = projection::check_camera(camera, where); !e.empty()) throw std::invalid_argument(e);
  return camera;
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
  f[kProprioGripper] = static_cast<float>(std::clamp(gripper_opening, 0.0, 1.0));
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
