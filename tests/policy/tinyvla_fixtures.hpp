// Small tinyvla checkpoints for the policy tests: a network of a few thousand parameters on 32² input
// with OpenVLA-layout statistics, so a test builds, saves and serves one in milliseconds.
#pragma once

#include <nlohmann/json.hpp>

#include <cmath>
#include <string>

#include "spacevla/tinyvla/checkpoint.hpp"

namespace spacevla::tinyvla::testing {

// OpenVLA-layout statistics for one key (translation q01/q99 +-1 cm, rotations +-0.1 rad).
inline std::string statistics_json(const std::string& key) {
  nlohmann::json action = {{"mean", {0, 0, 0, 0, 0, 0, 0.5}}, {"std", {1, 1, 1, 1, 1, 1, 0.5}},
                           {"min", {-0.02, -0.02, -0.02, -0.2, -0.2, -0.2, 0}}, {"max", {0.02, 0.02, 0.02, 0.2, 0.2, 0.2, 1}},
                           {"q01", {-0.01, -0.01, -0.01, -0.1, -0.1, -0.1, 0}}, {"q99", {0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 1}},
                           {"mask", {true, true, true, true, true, true, false}}};
  return nlohmann::json{{key, {{"action", action}, {"num_transitions", 10}, {"num_trajectories", 1}}}}.dump();
}

// A 64 x 48 camera 1 m above the origin looking straight down (optical axis -z of the world): world x
// is image right, world y image up, 50 px per metre-at-1-m.
inline projection::Camera down_camera() {
  projection::Camera c;
  c.intrinsics = {64, 48, 50.0, 50.0, 31.5, 23.5};
  c.T_world_cam.translation() = Eigen::Vector3d(0, 0, 1);
  c.T_world_cam.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  return c;
}

inline Checkpoint small_checkpoint(uint64_t seed = 1) {
  torch::manual_seed(seed);
  Checkpoint ck;
  ck.config.image_size = 32;
  ck.config.channels1 = 8;
  ck.config.channels2 = 8;
  ck.config.channels3 = 16;
  ck.config.keypoints = 4;
  ck.config.chunk = 3;
  ck.config.hidden = 32;
  ck.config.mixture_components = 2;
  ck.vocab.add("Pick up the object by the green region");
  ck.config.vocab_size = ck.vocab.size();
  for (int i = 0; i < kProprioDims; ++i) {
    ck.proprio.mean[i] = 0.1f * i;
    ck.proprio.std[i] = 1.0f;
  }
  ck.unnorm_key = "test_key";
  ck.statistics_json = statistics_json("test_key");
  ck.instruction = "Pick up the object by the green region";
  ck.net = TinyVlaNet(ck.config);
  return ck;
}

}  // namespace spacevla::tinyvla::testing
