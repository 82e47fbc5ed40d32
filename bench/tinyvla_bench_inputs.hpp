// What the tinyvla benches (bench_tinyvla, bench_trainer) feed a network that no dataset made:
// action statistics that leave actions as they are, and collect's static camera for the fovea.
#pragma once

#include <string>
#include <nlohmann/json.hpp>

#include "spacevla/projection/camera.hpp"

namespace spacevla::bench {

// dataset_statistics.json text under `key`: actions in [-1, 1], the gripper unnormalised (OpenVLA's mask).
inline std::string unit_action_statistics_json(const std::string& key) {
  nlohmann::json action = {{"q01", {-1, -1, -1, -1, -1, -1, 0}}, {"q99", {1, 1, 1, 1, 1, 1, 1}},
                           {"mean", {0, 0, 0, 0, 0, 0, 0}},    {"std", {1, 1, 1, 1, 1, 1, 1}},
                           {"min", {-1, -1, -1, -1, -1, -1, 0}}, {"max", {1, 1, 1, 1, 1, 1, 1}},
                           {"mask", {true, true, true, true, true, true, false}}};
  return nlohmann::json{{key, {{"action", action}, {"num_transitions", 1}, {"num_trajectories", 1}}}}.dump();
}

// collect's static camera: 224², fovy 45°, 1 m from the table.
inline projection::Camera static_camera() {
  projection::Camera camera;
  camera.intrinsics = {224, 224, 270.39, 270.39, 111.5, 111.5};
  camera.T_world_cam.translation() = Eigen::Vector3d(0, -0.6, 0.8);
  return camera;
}

}  // namespace spacevla::bench
