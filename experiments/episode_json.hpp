// JSON for what an episode records (collect's files, the demo's summary): one spelling of poses
// (p + q_wxyz, via projection/pose.hpp), cameras, task events, anchors and their image-space masks.
#pragma once

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "spacevla/projection/camera.hpp"
#include "spacevla/sim_backend/task_monitor.hpp"
#include "spacevla/v1/anchor.pb.h"

namespace spacevla::experiments {

nlohmann::json pose_json(const Eigen::Isometry3d& T);              // {"p": [x y z], "q_wxyz": [w x y z]}
nlohmann::json camera_json(const projection::Camera& camera);      // T_world_cam + intrinsics
nlohmann::json events_json(const sim_backend::TaskEvents& events);
nlohmann::json anchor_json(const v1::Anchor& anchor);              // as stored: parent, T_parent_anchor, radius
// kind, centre, visibility, and the visible and the hidden pixels (RenderMasks' RLE masks: count,
// bbox [x y w h], runs over the bbox row-major, alternating off/on lengths starting with off).
// Throws for PNG-encoded masks.
nlohmann::json mask_json(const v1::AnchorMask& mask);

}  // namespace spacevla::experiments
