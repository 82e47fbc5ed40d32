// tinyvla's TCP-centred fovea (model.hpp fovea_size): the window is cut around the TCP's image and
// its targets move with it, the camera round-trips through JSON, a network without a fovea grows into
// one with it computing the same actions, and the policy cuts the same window from the frame it is
// sent (refusing frames of another size than its recording camera's).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "spacevla/tinyvla/checkpoint.hpp"
#include "spacevla/tinyvla/tensors.hpp"
#include "spacevla/tinyvla/tinyvla_policy.hpp"
#include "tinyvla_fixtures.hpp"

namespace fs = std::filesystem;
using namespace spacevla;
using namespace spacevla::tinyvla;
using namespace spacevla::tinyvla::testing;

namespace {

Checkpoint with_fovea(Checkpoint ck, int size = 16) {
  ck.config.fovea_size = size;
  ck.config.fovea_keypoints = 4;
  ck.config.fovea_camera = down_camera();
  ck.net = TinyVlaNet(ck.config);
  return ck;
}

}  // namespace

TEST(TinyVlaFovea, TheWindowIsCentredOnTheTcpsImageAndItsTargetsMoveWithIt) {
  const projection::Camera cam = down_camera();
  // 0.11 m along world x is 5.5 px right of the principal point (fx 50 at 1 m); world y is image up.
  const Eigen::Vector3d p_world(0.11, 0.03, 0.0);
  Eigen::Vector2d uv;
  ASSERT_TRUE(cam.project_world(p_world, &uv));
  EXPECT_NEAR(uv.x(), 37.0, 1e-9);
  EXPECT_NEAR(uv.y(), 22.0, 1e-9);
  // The window's pixel (8, 8) is that frame pixel.
  const cv::Point o = fovea_origin(cam, p_world, 16, 0);
  EXPECT_EQ(o, cv::Point(29, 14));
  EXPECT_EQ(fovea_origin(cam, p_world, 16, 3), cv::Point(26, 11));  // the margin widens it each side
  cv::Mat3b frame(48, 64);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) frame(y, x) = cv::Vec3b(uint8_t(x), uint8_t(y), 7);
  cv::Mat3b window;
  cut_window(frame, o, 16, &window);
  ASSERT_EQ(window.size(), cv::Size(16, 16));
  EXPECT_EQ(window(8, 8), cv::Vec3b(37, 22, 7));
  EXPECT_EQ(window(0, 0), cv::Vec3b(29, 14, 7));
  // Beyond the frame the border repeats.
  cut_window(frame, cv::Point(-4, 40), 16, &window);
  EXPECT_EQ(window(0, 0), cv::Vec3b(0, 40, 7));
  EXPECT_EQ(window(15, 15), cv::Vec3b(11, 47, 7));
  // A mark at frame pixel (40, 20) is window pixel (11, 6) of the window at (29, 14).
  const float x = static_cast<float>(keypoint_xy_of_pixel(40, 64)), y = static_cast<float>(keypoint_xy_of_pixel(20, 48));
  const auto w = window_target(x, y, 64, 48, o, 16);
  EXPECT_NEAR(w[0], keypoint_xy_of_pixel(11, 16), 1e-6);
  EXPECT_NEAR(w[1], keypoint_xy_of_pixel(6, 16), 1e-6);
  // Outside the window, or no target: NaN.
  EXPECT_TRUE(std::isnan(window_target(static_cast<float>(keypoint_xy_of_pixel(2, 64)), y, 64, 48, o, 16)[0]));
  EXPECT_TRUE(std::isnan(window_target(std::nanf(""), y, 64, 48, o, 16)[1]));
  // A point behind the camera centres the window on the frame.
  EXPECT_EQ(fovea_origin(cam, Eigen::Vector3d(0, 0, 2), 16, 0), cv::Point(24, 16));
}

TEST(TinyVlaFovea, TheCameraRoundTripsThroughJsonAndBadFieldsAreNamed) {
  const projection::Camera cam = down_camera();
  const projection::Camera back = camera_from_json(camera_to_json(cam), "cam");
  EXPECT_TRUE(same_camera(cam, back));
  projection::Camera moved = cam;
  moved.T_world_cam.translation().x() += 1e-3;
  EXPECT_FALSE(same_camera(cam, moved));
  nlohmann::json j = camera_to_json(cam);
  j["intrinsics"]["fx"] = -3.0;
  try {
    camera_from_json(j, "config.fovea.camera");
    FAIL() << "accepted fx -3";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("fx"), std::string::npos) << e.what();
  }
  j = camera_to_json(cam);
  j.erase("T_world_cam");
  EXPECT_THROW(camera_from_json(j, "cam"), std::invalid_argument);
}

// A network without a fovea grown into one with it computes the same actions, whatever the window
// shows, until training moves the new weights; it refuses to run without its window.
TEST(TinyVlaFovea, AGrownNetworkStartsAsItsCheckpoint) {
  Checkpoint plain = small_checkpoint(5);
  Checkpoint foveal = with_fovea(small_checkpoint(6));
  grow_weights(plain.net, foveal.net);
  plain.net->eval();
  foveal.net->eval();
  torch::manual_seed(9);
  const auto images = torch::rand({2, 3, 32, 32});
  const auto window = torch::rand({2, 3, 16, 16});
  const auto proprio = torch::randn({2, kProprioDims});
  const auto words = torch::ones({2, 4}, torch::kInt64);
  torch::NoGradGuard no_grad;
  const auto a = plain.net->forward(images, proprio, words);
  const auto b = foveal.net->forward(images, torch::Tensor(), window, proprio, words);
  EXPECT_LT((a - b).abs().max().item<float>(), 1e-5f);
  EXPECT_THROW(foveal.net->forward(images, proprio, words), std::invalid_argument);
  EXPECT_THROW(foveal.net->forward(images, torch::Tensor(), torch::rand({2, 3, 8, 8}), proprio, words),
               std::invalid_argument);
  const auto kp = foveal.net->last_fovea_keypoints();
  ASSERT_EQ(kp.size(1), 4);
  EXPECT_LE(kp.abs().max().item<float>(), 1.0f);
  // Once fc1's fovea columns move, the window changes the output.
  for (auto& p : foveal.net->named_parameters())
    if (p.key() == "fc1.weight") p.value().narrow(1, p.value().size(1) - 12, 12).fill_(0.2);
  const auto c = foveal.net->forward(images, torch::Tensor(), window, proprio, words);
  const auto d = foveal.net->forward(images, torch::Tensor(), 1.0 - window, proprio, words);
  EXPECT_GT((c - d).abs().max().item<float>(), 1e-4f);
  // A fovea needs proprioception (the TCP it is centred on).
  Checkpoint blind = small_checkpoint(7);
  blind.config.use_proprio = false;
  blind.config.fovea_size = 16;
  blind.config.fovea_camera = down_camera();
  EXPECT_THROW(TinyVlaNet{blind.config}, std::invalid_argument);
}

// The policy cuts the window around the measured TCP from the frame it is sent: its action is the
// network's on exactly that window; a frame of another size than the recording camera's is refused
// naming the image.
TEST(TinyVlaFovea, ThePolicyCutsTheWindowAroundTheMeasuredTcp) {
  const fs::path dir = fs::temp_directory_path() / ("tinyvla_fovea_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  save_checkpoint(with_fovea(small_checkpoint(4)), dir.string());
  Checkpoint ck = load_checkpoint(dir.string());
  ASSERT_EQ(ck.config.fovea_size, 16);
  EXPECT_TRUE(same_camera(ck.config.fovea_camera, down_camera()));
  TinyVlaPolicyOptions no_ensemble;
  no_ensemble.temporal_ensemble = false;
  TinyVlaPolicy policy(dir.string(), no_ensemble);

  policy::PolicyInput in;
  in.rgb_marked = cv::Mat3b(48, 64);
  cv::randu(in.rgb_marked, 0, 255);
  in.instruction = "Pick up the object by the green region";
  in.robot = policy::RobotState{};
  in.robot->T_world_tcp.translation() = Eigen::Vector3d(0.1, 0.05, 0.2);
  const auto out = policy.predict(in);

  // The same by hand.
  cv::Mat3b small, window;
  downsample_frame(in.rgb_marked, 32, &small);
  cut_window(in.rgb_marked, fovea_origin(ck.config.fovea_camera, in.robot->T_world_tcp.translation(), 16, 0), 16,
             &window);
  auto image_u8 = torch::empty({1, 3, 32, 32}, torch::kUInt8), window_u8 = torch::empty({1, 3, 16, 16}, torch::kUInt8);
  put_image(small, 0, image_u8);
  put_image(window, 0, window_u8);
  Proprio p = ck.proprio.apply(proprio_features(in.robot->T_world_tcp, 1.0, policy::TaskStage::kPreGrasp));
  const auto words = ck.vocab.encode(in.instruction);
  torch::NoGradGuard no_grad;
  const auto decoded = decode_expectation(ck.net->forward(
      to_float_image(image_u8), torch::Tensor(), to_float_image(window_u8),
      torch::from_blob(p.data(), {1, kProprioDims}).clone(),
      torch::from_blob(const_cast<int64_t*>(words.data()), {1, static_cast<int64_t>(words.size())}, torch::kInt64).clone()))[0];
  policy::Action n{};
  for (int d = 0; d < kActionDims; ++d) n[static_cast<std::size_t>(d)] = decoded[0][d].item<float>();
  const auto stats = policy::DatasetStatistics::parse(ck.statistics_json, "test");
  const policy::Action expected = policy::ActionNormalizer(stats.at(ck.unnorm_key).action).unnormalize(n);
  for (std::size_t d = 0; d < 6; ++d) EXPECT_NEAR(out.action[d], expected[d], 1e-6) << d;

  // Another frame size than the camera's: refused, naming the image.
  in.rgb_marked = cv::Mat3b(48, 48, cv::Vec3b(1, 2, 3));
  try {
    policy.predict(in);
    FAIL() << "accepted a 48x48 frame for a 64x48 camera";
  } catch (const policy::PolicyError& e) {
    EXPECT_EQ(e.code(), policy::PolicyErrorCode::kInvalidArgument);
    EXPECT_EQ(std::string(e.what()).rfind("image: 48x48", 0), 0u) << e.what();
  }
  fs::remove_all(dir);
}
