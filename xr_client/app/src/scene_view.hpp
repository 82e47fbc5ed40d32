// What the XR client shows in the headset: the anchor server's scene rebuilt as a MuJoCo model (each
// object an asset mesh from assets/meshes at its current pose; the UR3 at home when the scene is the
// simulator's tabletop) and rendered per eye by MuJoCo's renderer (sim_backend::Renderer), with the
// controller ray, the hit point and every anchor drawn over it as MuJoCo marker geoms.
//
// Objects the server holds as uploaded meshes are not shown (the server does not echo mesh bytes back):
// the view says so once.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "spacevla/projection/camera.hpp"
#include "spacevla/v1/anchor.pb.h"

namespace spacevla::xr_client {

struct ViewOverlay {
  bool ray = false;
  Eigen::Vector3d ray_origin_world{0, 0, 0}, ray_direction_world{0, 0, -1};
  std::optional<Eigen::Vector3d> hit_world;  // the ray ends here when it hits
  struct Mark {
    v1::AnchorKind kind = v1::GRASP;
    Eigen::Vector3d p_world{0, 0, 0};
    double radius_m = 0.02;
  };
  std::vector<Mark> anchors;
};

struct SceneViewOptions {
  std::string assets_dir;  // holds meshes/<asset>.obj and robots/ur3_robot.xml
  int width = 1024, height = 1024;  // per-eye image, pixels
  bool shadows = false;   // MuJoCo's shadow pass costs as much as the frame on CPU
  double floor_z = -0.75;  // world z of the floor plane (the stage floor)
};

class SceneView {
 public:
  // Throws std::runtime_error naming the asset MuJoCo could not load, or the GL failure.
  SceneView(const v1::Scene& scene, const SceneViewOptions& options);
  ~SceneView();
  SceneView(const SceneView&) = delete;
  SceneView& operator=(const SceneView&) = delete;

  // Moves the objects to the scene's current poses (objects the view does not hold are ignored).
  void update_poses(const v1::Scene& scene);
  // Renders the view from an eye: T_world_eye in the OpenCV optical frame (x right, y down, z forward),
  // square-pixel intrinsics of the view's size. The returned image (RGB8, top row first) is reused by
  // the next call.
  const cv::Mat3b& render(const projection::Isometry3d& T_world_eye, const projection::Intrinsics& K,
                          const ViewOverlay& overlay);
  // Objects shown / skipped (uploaded meshes), for the application's messages.
  const std::vector<std::string>& shown() const { return shown_; }
  const std::vector<std::string>& skipped() const { return skipped_; }
  bool robot_shown() const { return robot_; }
  std::string gl_renderer() const;

  // The MJCF the view compiles for `scene` (exposed for tests).
  static std::string mjcf(const v1::Scene& scene, const SceneViewOptions& options, std::vector<std::string>* shown,
                          std::vector<std::string>* skipped, bool* robot);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::vector<std::string> shown_, skipped_;
  bool robot_ = false;
};

// The eye camera of an OpenXR view: T_world_eye (optical frame) from the view's pose in STAGE and
// T_world_stage, and intrinsics of a width x height image from its fov angles (radians; left and down
// negative). Square pixels: fy is set to fx, so a fov whose aspect differs from the image's is cut (or
// padded) vertically around its own centre line.
void eye_camera(const Eigen::Isometry3d& T_world_stage, const Eigen::Isometry3d& T_stage_view, double angle_left,
                double angle_right, double angle_up, double angle_down, int width, int height,
                projection::Isometry3d* T_world_eye, projection::Intrinsics* K);

}  // namespace spacevla::xr_client
