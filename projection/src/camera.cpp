#include "spacevla/projection/camera.hpp"

#include <cmath>
#include <sstream>

namespace spacevla::projection {

Vector2d Camera::pixel_from_normalized(const Vector2d& xy) const {
  const Distortion& d = distortion;
  const double x = xy.x(), y = xy.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
  const double xd = x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x);
  const double yd = y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y;
  return {intrinsics.fx * xd + intrinsics.cx, intrinsics.fy * yd + intrinsics.cy};
}

Vector2d Camera::normalized_from_pixel(const Vector2d& uv) const {
  const Vector2d target((uv.x() - intrinsics.cx) / intrinsics.fx, (uv.y() - intrinsics.cy) / intrinsics.fy);
  if (distortion.is_zero()) return target;
  const Distortion& d = distortion;
  Vector2d xy = target;  // distortion is a perturbation of the identity: start there
  for (int iter = 0; iter < 20; ++iter) {
    const double x = xy.x(), y = xy.y();
    const double r2 = x * x + y * y;
    const double radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
    const double dradial = d.k1 + r2 * (2.0 * d.k2 + 3.0 * r2 * d.k3);  // d(radial)/d(r2)
    const Vector2d f(x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x) - target.x(),
                     y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y - target.y());
    Eigen::Matrix2d J;
    J(0, 0) = radial + 2.0 * x * x * dradial + 2.0 * d.p1 * y + 6.0 * d.p2 * x;
    J(0, 1) = 2.0 * x * y * dradial + 2.0 * d.p1 * x + 2.0 * d.p2 * y;
    J(1, 0) = 2.0 * x * y * dradial + 2.0 * d.p1 * x + 2.0 * d.p2 * y;
    J(1, 1) = radial + 2.0 * y * y * dradial + 6.0 * d.p1 * y + 2.0 * d.p2 * x;
    const Vector2d step = J.partialPivLu().solve(f);
    if (!step.allFinite()) break;
    xy -= step;
    if (step.squaredNorm() < 1e-28) break;
  }
  return xy;
}

bool Camera::project_cam(const Vector3d& p_cam, Vector2d* uv) const {
  if (!(p_cam.z() > 0.0)) return false;
  *uv = pixel_from_normalized(Vector2d(p_cam.x() / p_cam.z(), p_cam.y() / p_cam.z()));
  return true;
}

Vector3d Camera::ray_cam(const Vector2d& uv) const {
  const Vector2d xy = normalized_from_pixel(uv);
  return Vector3d(xy.x(), xy.y(), 1.0).normalized();
}

std::string check_camera(const Camera& camera, const std::string& prefix) {
  const Intrinsics& K = camera.intrinsics;
  std::ostringstream msg;
  auto positive = [&](double v, const char* name) {
    if (!(std::isfinite(v) && v > 0.0)) {
      msg << prefix << ".intrinsics." << name << ": " << v << " must be positive and finite";
      return false;
    }
    return true;
  };
  if (K.width <= 0 || K.width > kMaxImageSide) {
    msg << prefix << ".intrinsics.width: " << K.width << " must be in [1, " << kMaxImageSide << "]";
    return msg.str();
  }
  if (K.height <= 0 || K.height > kMaxImageSide) {
    msg << prefix << ".intrinsics.height: " << K.height << " must be in [1, " << kMaxImageSide << "]";
    return msg.str();
  }
  if (!positive(K.fx, "fx") || !positive(K.fy, "fy")) return msg.str();
  if (!std::isfinite(K.cx) || !std::isfinite(K.cy)) {
    msg << prefix << ".intrinsics: principal point (" << K.cx << ", " << K.cy << ") is not finite";
    return msg.str();
  }
  const Distortion& d = camera.distortion;
  if (!(std::isfinite(d.k1) && std::isfinite(d.k2) && std::isfinite(d.p1) && std::isfinite(d.p2) &&
        std::isfinite(d.k3))) {
    return prefix + ".distortion: coefficients must be finite";
  }
  const Eigen::Matrix4d M = camera.T_world_cam.matrix();
  if (!M.allFinite()) return prefix + ".T_world_cam: pose is not finite";
  return {};
}

const std::vector<Eigen::Vector3f>* RayTable::directions_for(const Camera& camera, const std::function<bool()>& cancelled) {
  const Intrinsics& K = camera.intrinsics;
  const Distortion& d = camera.distortion;
  const bool same = K.width == intrinsics_.width && K.height == intrinsics_.height && K.fx == intrinsics_.fx &&
                    K.fy == intrinsics_.fy && K.cx == intrinsics_.cx && K.cy == intrinsics_.cy &&
                    d.k1 == distortion_.k1 && d.k2 == distortion_.k2 && d.p1 == distortion_.p1 &&
                    d.p2 == distortion_.p2 && d.k3 == distortion_.k3;
  if (same && !directions_.empty()) return &directions_;
  intrinsics_ = K;
  distortion_ = d;
  directions_.resize(static_cast<size_t>(K.width) * K.height);
  for (int v = 0; v < K.height; ++v) {
    if (cancelled && cancelled()) {
      release();
      return nullptr;
    }
    for (int u = 0; u < K.width; ++u) {
      directions_[static_cast<size_t>(v) * K.width + u] = camera.ray_cam(Vector2d(u, v)).cast<float>();
    }
  }
  return &directions_;
}

void RayTable::release() {
  std::vector<Eigen::Vector3f>().swap(directions_);
  intrinsics_ = Intrinsics{};
}

namespace {
// Rotation by pi about x: the same matrix maps MuJoCo camera axes to optical axes and back.
Eigen::Matrix3d R_mj_opt() { return Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal(); }
}  // namespace

Isometry3d T_world_cam_from_mujoco(const Isometry3d& T_world_mjcam) {
  Isometry3d T = T_world_mjcam;
  T.linear() = T_world_mjcam.linear() * R_mj_opt();
  return T;
}

Isometry3d T_world_mjcam_from_optical(const Isometry3d& T_world_cam) {
  Isometry3d T = T_world_cam;
  T.linear() = T_world_cam.linear() * R_mj_opt();
  return T;
}

Intrinsics intrinsics_from_mujoco_fovy(int width, int height, double fovy_deg) {
  const double f = 0.5 * height / std::tan(0.5 * fovy_deg * M_PI / 180.0);
  // MuJoCo's image spans [0, width] in continuous coordinates; OpenCV pixel centres are integers.
  return Intrinsics{width, height, f, f, 0.5 * width - 0.5, 0.5 * height - 0.5};
}

Isometry3d look_at(const Vector3d& eye, const Vector3d& target, const Vector3d& up) {
  const Vector3d z = (target - eye).normalized();         // forward
  Vector3d x = z.cross(up);                               // right (y is down)
  if (x.squaredNorm() < 1e-12) x = z.cross(Vector3d::UnitX());
  x.normalize();
  const Vector3d y = z.cross(x);
  Isometry3d T = Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = eye;
  return T;
}

}  // namespace spacevla::projection
