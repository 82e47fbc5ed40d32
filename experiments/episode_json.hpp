// JSON for what an episode records (collect's files, the demo's summary): one spelling of poses
// (p + q_wxyz, via projection/pose.hpp), cameras, task events, anchors and their image-space masks.
#pragma once

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <string>

#include "spacevla/projection/camera.hpp"
#include "spacevla/sim_backend/task_monitor.hpp"
#include "spacevla/v1/anchor.pb.h"

namespace spacevla::experiments {

nlohmann::json pose_json(const Eigen::Isometry3d& T);              // {"p": [x y z], "q_wxyz": [w x y z]}
// pose_json's inverse; throws std::runtime_error naming `what` for a malformed or non-unit pose.
Eigen::Isometry3d pose_from_json(const nlohmann::json& j, const std::string& what);
// T_world_cam + intrinsics + distortion {k1 k2 p1 p2 k3} (OpenCV's, projection/camera.hpp)
nlohmann::json camera_json(const projection::Camera& camera);
nlohmann::json events_json(const sim_backend::TaskEvents& events);
nlohmann::json anchor_json(const v1::Anchor& anchor);              // as stored: parent, T_parent_anchor, radius
// kind, centre, visibility, and the visible and the hidden pixels (RenderMasks' RLE masks: count,
// bbox [x y w h], runs over the bbox row-major, alternating off/on lengths starting with off).
// Throws for PNG-encoded masks.
nlohmann::json mask_json(const v1::AnchorMask& mask);

}  // namespace spacevla::experiments
