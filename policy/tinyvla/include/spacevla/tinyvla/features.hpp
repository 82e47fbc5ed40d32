// What tinyvla sees, computed one way for training and for acting (so the two cannot drift apart):
//   * the frame: RGB8, area-averaged (cv::INTER_AREA) from any size to image_size² — averaging keeps a
//     few-pixel mark as a fainter blob instead of dropping it, which nearest or bilinear sampling can;
//   * proprioception, kProprioDims floats: p_world_tcp (m, 3), the x and y columns of R_world_tcp (6),
//     gripper opening [0 closed, 1 open], task stage (0 PRE_GRASP, 1 POST_GRASP); standardised with the
//     training split's mean / std (ProprioNormalizer, stored with the weights);
//   * depth (models with use_depth): metres along the optical axis, area-averaged to image_size² and
//     kept as uint16 millimetres; pixels with no surface (+inf, NaN, <= 0) count as kFarDepthM, so
//     averaging never mixes "unknown" in as 0.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <array>
#include <nlohmann/json_fwd.hpp>
#include <string>

#include "spacevla/policy/policy_input.hpp"
#include "spacevla/projection/camera.hpp"
#include "spacevla/tinyvla/model.hpp"

namespace spacevla::tinyvla {

using Proprio = std::array<float, kProprioDims>;
inline constexpr int kProprioGripper = 9;  // the gripper opening's index in Proprio (below)
inline constexpr int kProprioRotationFirst = 3, kProprioRotationDims = 6;  // R_world_tcp's x and y columns

// What keypoints 0, 1 and 2 are taught to find in a frame (trainer.hpp mark_heatmap_loss): the grasp
// mark's centre, the place mark's centre and the TCP's image, as {x0, y0, x1, y1, x2, y2} in
// image-normalised coordinates (model.hpp keypoint_xy_of_pixel); NaN where the frame does not show it
// (no anchors, the grasp mark after the grasp, a mark wholly hidden, a point outside the image).
// Why the TCP: with the target and the gripper both located in the image, "move the gripper onto the
// mark" is one relation the network learns across episodes; with the target in pixels and the gripper
// only in metres (proprioception) it has to learn the camera's projection from ~100 distinct goals.
inline constexpr int kKeypointTargets = 3;
using KeypointTargets = std::array<float, 2 * kKeypointTargets>;
KeypointTargets no_keypoint_targets();
// Sets the grasp (or place) mark from its centre in a width x height frame; a mark with no visible
// pixel stays NaN (the network cannot see it).
void set_mark(KeypointTargets* targets, bool grasp, double centre_u_px, double centre_v_px, int visible_pixels,
              int width, int height);
// Sets the TCP's target: p_world_tcp projected through `camera` (its intrinsics give the frame size).
void set_tcp(KeypointTargets* targets, const projection::Camera& camera, const Eigen::Vector3d& p_world_tcp);

// `rgb` (any size) -> `out` image_size x image_size RGB8. Reuses out's buffer.
void downsample_frame(const cv::Mat3b& rgb, int image_size, cv::Mat3b* out);

inline constexpr float kFarDepthM = 3.0f;  // past the tabletop scene's far wall: "no surface"
using DepthMm = cv::Mat_<uint16_t>;
// `depth_m` (any size, metres) -> `out` image_size² millimetres (see above). Reuses out's buffer.
void downsample_depth(const cv::Mat1f& depth_m, int image_size, DepthMm* out);

// The fovea (model.hpp fovea_size): the top-left pixel of the size² window centred, to the nearest
// pixel, on the image of p_world_tcp through `camera`, widened by `margin` pixels on each side (room for
// random shifts while training; 0 when acting). A point behind the camera centres it on the frame.
cv::Point fovea_origin(const projection::Camera& camera, const Eigen::Vector3d& p_world_tcp, int size, int margin);
// The side² pixels of `frame` from `origin` into `out` (reusing its buffer); pixels beyond the frame
// repeat its border, as the random shifts do.
void cut_window(const cv::Mat3b& frame, cv::Point origin, int side, cv::Mat3b* out);
// The mark window (model.hpp mark_window_size): the window centred on the grasp mark as the frame shows
// it, found from the pixels alone so training and acting agree and a policy needs nothing but the marked
// frame. A grasp-mark pixel is one the overlay turned green: its green exceeds both red and blue by at
// least kGraspMarkGreenExcess. Compositing (1 - a) x + a (0, 255, 0) at the overlay's default a = 0.5
// gives g - max(r, b) >= 127 - (max(r, b) - g) / 2 on any pixel whose own green is within ~125 of its
// red and blue, while the scene (grey parts, brown table, blue arm, the blue place mark) stays below
// 0; the ghost hatch of a hidden part is drawn at the same alpha and counts, its faint fill does not.
inline constexpr int kGraspMarkGreenExcess = 64;
inline constexpr int kGraspMarkMinPixels = 2;
// The centroid (pixels, u right, v down) of the frame's grasp-mark pixels; false where fewer than
// kGraspMarkMinPixels are (no grasp anchor drawn: after the grasp, no anchors, off-frame).
bool grasp_mark_centre_px(const cv::Mat3b& rgb_marked, Eigen::Vector2d* centre_uv_px);
// The mark window's top-left pixel: size² centred on the grasp mark's centroid, widened by `margin` as
// fovea_origin is; where the frame shows no grasp mark, on the TCP's image (fovea_origin): after the
// grasp the window follows the gripper. *on_mark (optional) says which.
cv::Point mark_window_origin(const projection::Camera& camera, const cv::Mat3b& rgb_marked,
                             const Eigen::Vector3d& p_world_tcp, int size, int margin, bool* on_mark = nullptr);
// A window target: frame-normalised keypoint coordinates (KeypointTargets, of a width x height frame)
// -> the same point in a side² window at `origin`, window-normalised; NaN stays NaN, and a point
// outside the window becomes NaN (the window does not show it).
std::array<float, 2> window_target(float x, float y, int width, int height, cv::Point origin, int side);

// A camera as JSON ({"intrinsics": {width, height, fx, fy, cx, cy}, "distortion": {k1, k2, p1, p2, k3},
// "T_world_cam": {"p": [3], "q_wxyz": [4]}}: collect's annotations.json form) and back;
// camera_from_json throws std::invalid_argument naming the field under `where`.
nlohmann::json camera_to_json(const projection::Camera& camera);
// The same camera to well under a pixel (1e-6 in every number; JSON round trips differ in the last bits).
bool same_camera(const projection::Camera& a, const projection::Camera& b);
projection::Camera camera_from_json(const nlohmann::json& j, const std::string& where);

Proprio proprio_features(const Eigen::Isometry3d& T_world_tcp, double gripper_opening, policy::TaskStage stage);

struct ProprioNormalizer {
  Proprio mean{}, std{};  // std floored (kMinStd) so a constant feature does not blow up
  static constexpr float kMinStd = 1e-3f;
  Proprio apply(const Proprio& raw) const;
  nlohmann::json to_json() const;
  static ProprioNormalizer from_json(const nlohmann::json& j);  // throws std::invalid_argument naming the field
};

}  // namespace spacevla::tinyvla
