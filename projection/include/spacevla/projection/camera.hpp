// The camera model: OpenCV pinhole + Brown-Conrady distortion (k1 k2 p1 p2 k3), exactly as
// cv::projectPoints applies it, and the one place where MuJoCo's camera convention is converted.
//
// Frames: the camera frame is OpenCV's optical frame (x right, y down, z forward). Pixel centres sit
// at integer coordinates: the top-left pixel's centre is (u, v) = (0, 0); u grows right, v grows down.
#pragma once

#include <string>
#include <functional>
#include <vector>

#include "spacevla/projection/pose.hpp"

namespace spacevla::projection {

// Largest image side a camera may have (check_camera); servers cap width x height lower still.
inline constexpr int kMaxImageSide = 16384;

struct Intrinsics {
  int width = 0;   // pixels
  int height = 0;  // pixels
  double fx = 0, fy = 0;  // focal lengths, pixels
  double cx = 0, cy = 0;  // principal point, pixels
};

struct Distortion {
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
  bool is_zero() const { return k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0 && k3 == 0; }
};

struct Camera {
  Intrinsics intrinsics;
  Distortion distortion;
  Isometry3d T_world_cam = Isometry3d::Identity();

  // Normalised image coordinates (x/z, y/z) -> distorted pixel. No validity checks (hot path).
  Vector2d pixel_from_normalized(const Vector2d& xy) const;
  // Inverse of pixel_from_normalized by Gauss-Newton; converges to ~1e-12 inside the image for any
  // physically plausible distortion.
  Vector2d normalized_from_pixel(const Vector2d& uv) const;

  // Point in the camera frame -> pixel. False (uv untouched) when the point is not in front (z <= 0).
  bool project_cam(const Vector3d& p_cam, Vector2d* uv) const;
  bool project_world(const Vector3d& p_world, Vector2d* uv) const {
    return project_cam(T_world_cam.inverse() * p_world, uv);
  }
  // Unit direction, in the camera frame, of the ray through pixel (u, v).
  Vector3d ray_cam(const Vector2d& uv) const;
  // Same ray in the world frame; origin is T_world_cam.translation().
  Vector3d ray_world(const Vector2d& uv) const { return T_world_cam.linear() * ray_cam(uv); }
};

// Empty when the camera is usable; otherwise a message that names the bad field with the `prefix`
// (e.g. "camera.intrinsics.fx: -3 must be positive and finite").
std::string check_camera(const Camera& camera, const std::string& prefix);

// Per-pixel unit ray directions in the camera frame, cached for one set of intrinsics + distortion.
// Distorted cameras need an iterative undistortion per pixel, so masks look rays up here instead;
// the table is rebuilt only when the intrinsics or distortion change.
class RayTable {
 public:
  // Returns the table for `camera`, rebuilding it when needed. Row-major, width*height entries.
  // `cancelled`, when set, is polled once per row while rebuilding: a true answer abandons the
  // table (nothing half-built is kept) and returns nullptr.
  const std::vector<Eigen::Vector3f>* directions_for(const Camera& camera, const std::function<bool()>& cancelled = {});
  // Frees the table (a large camera's table is width*height*12 bytes).
  void release();

 private:
  Intrinsics intrinsics_{};
  Distortion distortion_{};
  std::vector<Eigen::Vector3f> directions_;
};

// ---- MuJoCo convention (the only place it is converted) -------------------------------------------
// A MuJoCo camera looks down its own -z axis with +y up and +x right. The optical frame is that frame
// rotated by pi about x: x_opt = x_mj, y_opt = -y_mj, z_opt = -z_mj.
Isometry3d T_world_cam_from_mujoco(const Isometry3d& T_world_mjcam);
Isometry3d T_world_mjcam_from_optical(const Isometry3d& T_world_cam);
// Ideal pinhole intrinsics of a MuJoCo camera with vertical field of view `fovy_deg` rendering
// width x height pixels (square pixels, principal point at the image centre).
Intrinsics intrinsics_from_mujoco_fovy(int width, int height, double fovy_deg);

// A camera at `eye` looking at `target` with image "up" close to world `up` (convenience for demos
// and tests).
Isometry3d look_at(const Vector3d& eye, const Vector3d& target, const Vector3d& up = Vector3d::UnitZ());

}  // namespace spacevla::projection
