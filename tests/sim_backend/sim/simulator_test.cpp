#include "spacevla/sim_backend/simulator.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>
#include <set>

namespace spacevla::sim_backend {
namespace {

SimOptions test_options() {
  SimOptions o;
  o.assets_dir = SPACEVLA_ASSETS_DIR;
  return o;
}

// The object's body label at the pixel where the camera model projects its centre (3x3 window).
bool object_seen_at_its_projection(const Simulator& sim) {
  const SimObservation& obs = sim.observation();
  const Eigen::Vector3d centre = site_pose(sim.data(), sim.indices().object_center_site).translation();
  Eigen::Vector2d uv;
  if (!obs.camera.project_world(centre, &uv)) return false;
  const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
  for (int dv = -1; dv <= 1; ++dv) {
    for (int du = -1; du <= 1; ++du) {
      const int uu = u + du, vv = v + dv;
      if (uu < 0 || vv < 0 || uu >= obs.frame.body_id.cols || vv >= obs.frame.body_id.rows) continue;
      if (obs.frame.body_id(vv, uu) == sim.indices().object_body) return true;
    }
  }
  return false;
}

TEST(Simulator, EpisodesAreDeterministicPerSeed) {
  Simulator sim(test_options());
  EpisodeConfig config;
  config.seed = 7;
  sim.reset(config);
  const EpisodeInfo first = sim.episode();
  const cv::Mat3b first_rgb = sim.observation().frame.rgb.clone();
  sim.reset(config);
  EXPECT_EQ(sim.episode().object, first.object);
  EXPECT_EQ(sim.episode().affordance, first.affordance);
  EXPECT_EQ(sim.episode().spec.x, first.spec.x);
  EXPECT_EQ(sim.episode().spec.yaw, first.spec.yaw);
  EXPECT_EQ(sim.episode().anchors.p_world_place, first.anchors.p_world_place);
  EXPECT_EQ(cv::norm(sim.observation().frame.rgb, first_rgb, cv::NORM_INF), 0.0);
  // Seeds spread over objects, affordances and poses; place spots keep their distance.
  std::set<std::string> seen;
  for (uint64_t seed = 0; seed < 12; ++seed) {
    config.seed = seed;
    sim.reset(config);
    seen.insert(sim.episode().object + "/" + sim.episode().affordance);
    const EpisodeInfo& e = sim.episode();
    EXPECT_TRUE(kReachRegion.contains(e.spec.x, e.spec.y));
    EXPECT_GE((e.anchors.p_world_place.head<2>() - Eigen::Vector2d(e.spec.x, e.spec.y)).norm(), 0.15 - 1e-9);
    EXPECT_NEAR((e.T_object_grasp.translation() - e.anchors.p_object_grasp).norm(), 0.0, 1e-6);
  }
  EXPECT_GE(seen.size(), 5u);
}

TEST(Simulator, ObservationsCarryACameraModelThatMatchesTheRender) {
  Simulator sim(test_options());
  for (CameraMotion motion : {CameraMotion::kStatic, CameraMotion::kOrbit, CameraMotion::kJitter}) {
    EpisodeConfig config;
    config.seed = 3;
    config.object = "thermos";
    config.camera_motion = motion;
    config.want_segmentation = true;
    config.want_depth = true;
    const SimObservation& obs = sim.reset(config);
    ASSERT_EQ(obs.frame.rgb.cols, 224);
    ASSERT_EQ(obs.frame.rgb.rows, 224);
    EXPECT_EQ(obs.camera.intrinsics.width, 224);
    const Eigen::Isometry3d T0 = obs.camera.T_world_cam;
    EXPECT_TRUE(object_seen_at_its_projection(sim)) << "motion " << static_cast<int>(motion);
    const std::array<double, 7> hold = {0, 0, 0, 0, 0, 0, 1};
    for (int i = 0; i < 5; ++i) sim.step(hold);
    EXPECT_TRUE(object_seen_at_its_projection(sim)) << "motion " << static_cast<int>(motion);
    const double moved = (sim.observation().camera.T_world_cam.translation() - T0.translation()).norm();
    if (motion == CameraMotion::kStatic) {
      EXPECT_EQ(moved, 0.0);
    } else {
      EXPECT_GT(moved, 1e-4) << "motion " << static_cast<int>(motion);
    }
  }
}

TEST(Simulator, StepsMoveTheRobotAndBadActionsLeaveTheEpisodeIntact) {
  Simulator sim(test_options());
  EXPECT_THROW(sim.step({0, 0, 0, 0, 0, 0, 1}), std::logic_error);
  EpisodeConfig config;
  config.seed = 11;
  sim.reset(config);
  const double z0 = sim.observation().T_world_tcp.translation().z();
  for (int i = 0; i < 5; ++i) sim.step({0, 0, 0.01, 0, 0, 0, 1});
  EXPECT_NEAR(sim.observation().T_world_tcp.translation().z() - z0, 0.05, 0.005);
  EXPECT_EQ(sim.observation().step_index, 5);
  EXPECT_NEAR(sim.observation().time_s, 0.5, 1e-9);
  EXPECT_NEAR(sim.observation().gripper_opening, 1.0, 0.02);
  const double t = sim.observation().time_s;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  try {
    sim.step({0, 0, nan, 0, 0, 0, 1});
    FAIL() << "expected invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("action[2]"), std::string::npos) << e.what();
  }
  const double six[6] = {0, 0, 0, 0, 0, 0};
  EXPECT_THROW(sim.step(six, 6), std::invalid_argument);
  EXPECT_EQ(sim.observation().time_s, t);
  EXPECT_EQ(sim.observation().step_index, 5);
  sim.step({0, 0, 0, 0, 0, 0, 0});  // the episode goes on: close the gripper
  for (int i = 0; i < 4; ++i) sim.step({0, 0, 0, 0, 0, 0, 0});
  EXPECT_LT(sim.observation().gripper_opening, 0.05);
  EXPECT_FALSE(sim.observation().events.done);
}

TEST(Simulator, BadEpisodeConfigsFailClearlyAndKeepThePreviousEpisode) {
  Simulator sim(test_options());
  EpisodeConfig config;
  config.seed = 1;
  config.object = "mug";
  sim.reset(config);
  const double x = sim.episode().spec.x;
  auto expect_error = [&](EpisodeConfig bad, const std::string& needle) {
    try {
      sim.reset(bad);
      ADD_FAILURE() << "expected an error mentioning " << needle;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
    EXPECT_EQ(sim.episode().object, "mug");
    EXPECT_EQ(sim.episode().spec.x, x);
  };
  EpisodeConfig bad = config;
  bad.object = "teapot";
  expect_error(bad, "object");
  bad = config;
  bad.affordance = "spout";
  expect_error(bad, "handle, rim");
  bad = config;
  bad.width = 4;
  expect_error(bad, "image size");
  bad = config;
  bad.camera_motion = CameraMotion::kScripted;
  expect_error(bad, "camera_path: scripted camera motion needs at least one point");
  bad.camera_path = {{Eigen::Vector3d(1.0, 0, 0.5), Eigen::Vector3d(0.3, 0, 0.05)},
                     {Eigen::Vector3d(1.0, 0.1, 0.5), Eigen::Vector3d(1.0, 0.1, 0.5)}};
  expect_error(bad, "camera_path[1]: eye_world and target_world are less than 1 mm apart");
  bad.camera_path[1].target_world.x() = std::nan("");
  expect_error(bad, "camera_path[1]: not finite");
  bad.camera_path.assign(kMaxCameraPathPoints + 1, bad.camera_path[0]);
  expect_error(bad, "over the limit of 100000");
  bad.camera_motion = CameraMotion::kOrbit;
  bad.camera_path.resize(1);
  expect_error(bad, "camera motion is not scripted");
  EXPECT_THROW(parse_camera_motion("dolly"), std::invalid_argument);
}

TEST(Simulator, ScriptedCameraFollowsItsPath) {
  Simulator sim(test_options());
  EpisodeConfig config;
  config.seed = 2;
  config.camera_motion = CameraMotion::kScripted;
  config.camera_path = {{Eigen::Vector3d(1.0, 0.0, 0.5), Eigen::Vector3d(0.3, 0, 0.05)},
                        {Eigen::Vector3d(0.9, 0.3, 0.5), Eigen::Vector3d(0.3, 0, 0.05)}};
  sim.reset(config);
  EXPECT_NEAR((sim.observation().camera.T_world_cam.translation() - Eigen::Vector3d(1.0, 0.0, 0.5)).norm(), 0, 1e-9);
  sim.step({0, 0, 0, 0, 0, 0, 1});
  EXPECT_NEAR((sim.observation().camera.T_world_cam.translation() - Eigen::Vector3d(0.9, 0.3, 0.5)).norm(), 0, 1e-9);
  sim.step({0, 0, 0, 0, 0, 0, 1});  // past the end: the last pose holds
  EXPECT_NEAR((sim.observation().camera.T_world_cam.translation() - Eigen::Vector3d(0.9, 0.3, 0.5)).norm(), 0, 1e-9);
}

}  // namespace
}  // namespace spacevla::sim_backend
