// tinyvla's grasp-mark window (model.hpp mark_window_size): the grasp mark is found from the overlay's
// green pixels alone (the scene's colours and the blue place mark are not), the window is centred on it
// and falls back to the TCP's image, a fovea network grows into a mark-window one computing the same
// actions, the checkpoint keeps the window, and the policy cuts it from the frame it is sent.
#include <gtest/gtest.h>

#include <filesystem>

#include "spacevla/projection/overlay.hpp"
#include "spacevla/tinyvla/checkpoint.hpp"
#include "spacevla/tinyvla/tensors.hpp"
#include "spacevla/tinyvla/tinyvla_policy.hpp"
#include "tinyvla_fixtures.hpp"

namespace fs = std::filesystem;
using namespace spacevla;
using namespace spacevla::tinyvla;
using namespace spacevla::tinyvla::testing;

namespace {

// A visible rectangular footprint (what the anchor server's renderer would return for a small mark).
projection::AnchorMask rect_mask(const cv::Rect& r) {
  projection::AnchorMask m;
  m.roi = r;
  m.storage.assign(static_cast<std::size_t>(r.area()), projection::kMaskVisible);
  m.roi_mask = cv::Mat1b(r.height, r.width, m.storage.data());
  m.bbox = r;
  m.pixel_count = r.area();
  m.centre_in_front = true;
  m.visible_fraction = 1.0;
  return m;
}

// The tabletop's colours in bands: grey parts, white rims, the brown table, the blue arm.
cv::Mat3b scene_frame() {
  cv::Mat3b f(48, 64);
  const cv::Vec3b colours[] = {{150, 150, 150}, {250, 250, 250}, {170, 110, 70}, {40, 90, 200}};
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) f(y, x) = colours[(x / 16) % 4];
  return f;
}

Checkpoint with_windows(Checkpoint ck, int mark_size) {
  ck.config.fovea_size = 16;
  ck.config.fovea_keypoints = 4;
  ck.config.fovea_camera = down_camera();
  ck.config.mark_window_size = mark_size;
  ck.config.mark_window_keypoints = 3;
  ck.net = TinyVlaNet(ck.config);
  return ck;
}

}  // namespace

TEST(TinyVlaMarkWindow, TheGraspMarkIsFoundFromTheOverlaysGreenAlone) {
  cv::Mat3b frame = scene_frame();
  Eigen::Vector2d uv;
  EXPECT_FALSE(grasp_mark_centre_px(frame, &uv));  // the scene has no green
  // The blue place mark composited at the overlay's default alpha is not a grasp mark.
  const projection::OverlayStyle style;
  projection::composite(rect_mask(cv::Rect(2, 30, 12, 10)), style.place_rgb, style.alpha, &frame);
  EXPECT_FALSE(grasp_mark_centre_px(frame, &uv));
  // A 4 x 3 grasp mark straddling the white band and the brown table (x 30..33, y 10..12).
  projection::composite(rect_mask(cv::Rect(30, 10, 4, 3)), style.grasp_rgb, style.alpha, &frame);
  ASSERT_TRUE(grasp_mark_centre_px(frame, &uv));
  EXPECT_NEAR(uv.x(), 31.5, 1e-9);
  EXPECT_NEAR(uv.y(), 11.0, 1e-9);
  // Over the blue arm too.
  cv::Mat3b arm = scene_frame();
  projection::composite(rect_mask(cv::Rect(50, 20, 2, 2)), style.grasp_rgb, style.alpha, &arm);
  ASSERT_TRUE(grasp_mark_centre_px(arm, &uv));
  EXPECT_NEAR(uv.x(), 50.5, 1e-9);
  EXPECT_NEAR(uv.y(), 20.5, 1e-9);
  // One stray pixel is not a mark (kGraspMarkMinPixels).
  cv::Mat3b stray = scene_frame();
  projection::composite(rect_mask(cv::Rect(5, 5, 1, 1)), style.grasp_rgb, style.alpha, &stray);
  EXPECT_FALSE(grasp_mark_centre_px(stray, &uv));
}

TEST(TinyVlaMarkWindow, TheWindowIsCentredOnTheMarkElseOnTheTcp) {
  const projection::Camera cam = down_camera();
  const Eigen::Vector3d p_world_tcp(0.11, 0.03, 0.0);  // image (37, 22)
  cv::Mat3b frame = scene_frame();
  bool on_mark = true;
  // No mark (after the grasp): the TCP's window, exactly the fovea's.
  EXPECT_EQ(mark_window_origin(cam, frame, p_world_tcp, 16, 2, &on_mark), fovea_origin(cam, p_world_tcp, 16, 2));
  EXPECT_FALSE(on_mark);
  const projection::OverlayStyle style;
  projection::composite(rect_mask(cv::Rect(9, 30, 3, 3)), style.grasp_rgb, style.alpha, &frame);  // centre (10, 31)
  const cv::Point o = mark_window_origin(cam, frame, p_world_tcp, 16, 0, &on_mark);
  EXPECT_TRUE(on_mark);
  EXPECT_EQ(o, cv::Point(10 - 8, 31 - 8));  // the window's pixel (8, 8) is the mark's centre
  EXPECT_EQ(mark_window_origin(cam, frame, p_world_tcp, 16, 3), cv::Point(10 - 8 - 3, 31 - 8 - 3));
  cv::Mat3b window;
  cut_window(frame, o, 16, &window);
  EXPECT_EQ(window(8, 8), frame(31, 10));
  EXPECT_GT(int(window(8, 8)[1]) - std::max(window(8, 8)[0], window(8, 8)[2]), kGraspMarkGreenExcess);
}

// A fovea network grown into one with a mark window computes the same actions whatever the window
// shows; it refuses to run without the window; once fc1's new columns move, the window matters; the
// checkpoint keeps the window; a mark window without a fovea is refused.
TEST(TinyVlaMarkWindow, AFoveaNetworkGrowsIntoAMarkWindowNetwork) {
  Checkpoint foveal = with_windows(small_checkpoint(5), 0);
  Checkpoint marked = with_windows(small_checkpoint(6), 16);
  grow_weights(foveal.net, marked.net);
  foveal.net->eval();
  marked.net->eval();
  torch::manual_seed(9);
  const auto images = torch::rand({2, 3, 32, 32});
  const auto fovea = torch::rand({2, 3, 16, 16});
  const auto window = torch::rand({2, 3, 16, 16});
  const auto proprio = torch::randn({2, kProprioDims});
  const auto words = torch::ones({2, 4}, torch::kInt64);
  torch::NoGradGuard no_grad;
  const auto a = foveal.net->forward(images, torch::Tensor(), fovea, proprio, words);
  const auto b = marked.net->forward(images, torch::Tensor(), fovea, window, proprio, words, nullptr, nullptr);
  EXPECT_LT((a - b).abs().max().item<float>(), 1e-5f);
  EXPECT_THROW(marked.net->forward(images, torch::Tensor(), fovea, proprio, words), std::invalid_argument);
  EXPECT_THROW(marked.net->forward(images, torch::Tensor(), fovea, torch::rand({2, 3, 8, 8}), proprio, words, nullptr,
                                   nullptr),
               std::invalid_argument);
  // fc1's last 2 x 3 keypoint + 32 pooled columns read the mark window.
  for (auto& p : marked.net->named_parameters())
    if (p.key() == "fc1.weight") p.value().narrow(1, p.value().size(1) - 38, 38).fill_(0.2);
  const auto c = marked.net->forward(images, torch::Tensor(), fovea, window, proprio, words, nullptr, nullptr);
  const auto d = marked.net->forward(images, torch::Tensor(), fovea, 1.0 - window, proprio, words, nullptr, nullptr);
  EXPECT_GT((c - d).abs().max().item<float>(), 1e-4f);
  const auto config = config_from_json(config_to_json(marked.config));
  EXPECT_EQ(config.mark_window_size, 16);
  EXPECT_EQ(config.mark_window_keypoints, 3);
  EXPECT_FALSE(config_to_json(foveal.config).contains("mark_window"));  // fovea checkpoints keep their form
  Checkpoint no_fovea = small_checkpoint(7);
  no_fovea.config.mark_window_size = 16;
  EXPECT_THROW(TinyVlaNet{no_fovea.config}, std::invalid_argument);
}

// The policy cuts the window around the green mark of the frame it is sent: its action is the
// network's on exactly that window.
TEST(TinyVlaMarkWindow, ThePolicyCutsTheWindowAroundTheGreenMark) {
  const fs::path dir = fs::temp_directory_path() / ("tinyvla_mark_window_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  Checkpoint saved = with_windows(small_checkpoint(4), 16);
  {
    torch::NoGradGuard no_grad;  // so the window visibly matters
    for (auto& p : saved.net->named_parameters())
      if (p.key() == "fc1.weight") p.value().narrow(1, p.value().size(1) - 38, 38).fill_(0.3);
  }
  save_checkpoint(saved, dir.string());
  Checkpoint ck = load_checkpoint(dir.string());
  ASSERT_EQ(ck.config.mark_window_size, 16);
  TinyVlaPolicyOptions no_ensemble;
  no_ensemble.temporal_ensemble = false;
  TinyVlaPolicy policy(dir.string(), no_ensemble);

  policy::PolicyInput in;
  in.rgb_marked = scene_frame();
  const projection::OverlayStyle style;
  projection::composite(rect_mask(cv::Rect(44, 6, 3, 2)), style.grasp_rgb, style.alpha, &in.rgb_marked);
  in.instruction = "Pick up the object by the green region";
  in.robot = policy::RobotState{};
  in.robot->T_world_tcp.translation() = Eigen::Vector3d(-0.1, -0.05, 0.2);
  const auto out = policy.predict(in);

  auto action_on = [&](const cv::Point& mark_origin) {
    cv::Mat3b small, fovea, window;
    downsample_frame(in.rgb_marked, 32, &small);
    cut_window(in.rgb_marked, fovea_origin(ck.config.fovea_camera, in.robot->T_world_tcp.translation(), 16, 0), 16,
               &fovea);
    cut_window(in.rgb_marked, mark_origin, 16, &window);
    auto image_u8 = torch::empty({1, 3, 32, 32}, torch::kUInt8);
    auto fovea_u8 = torch::empty({1, 3, 16, 16}, torch::kUInt8), window_u8 = torch::empty({1, 3, 16, 16}, torch::kUInt8);
    put_image(small, 0, image_u8);
    put_image(fovea, 0, fovea_u8);
    put_image(window, 0, window_u8);
    Proprio p = ck.proprio.apply(proprio_features(in.robot->T_world_tcp, 1.0, policy::TaskStage::kPreGrasp));
    const auto words = ck.vocab.encode(in.instruction);
    torch::NoGradGuard no_grad;
    const auto decoded = decode_expectation(ck.net->forward(
        to_float_image(image_u8), torch::Tensor(), to_float_image(fovea_u8), to_float_image(window_u8),
        torch::from_blob(p.data(), {1, kProprioDims}).clone(),
        torch::from_blob(const_cast<int64_t*>(words.data()), {1, static_cast<int64_t>(words.size())}, torch::kInt64)
            .clone(),
        nullptr, nullptr))[0];
    policy::Action n{};
    for (int d = 0; d < kActionDims; ++d) n[static_cast<std::size_t>(d)] = decoded[0][d].item<float>();
    const auto stats = policy::DatasetStatistics::parse(ck.statistics_json, "test");
    return policy::ActionNormalizer(stats.at(ck.unnorm_key).action).unnormalize(n);
  };
  // The mark's centre (45, 6.5) rounds to (45, 7) (half away from zero): the window's pixel (8, 8).
  const policy::Action expected = action_on(cv::Point(45 - 8, 7 - 8));
  for (std::size_t d = 0; d < 6; ++d) EXPECT_NEAR(out.action[d], expected[d], 1e-6) << d;
  // Not the TCP's window: the network tells the two apart.
  const policy::Action at_tcp =
      action_on(fovea_origin(ck.config.fovea_camera, in.robot->T_world_tcp.translation(), 16, 0));
  double differs = 0;
  for (std::size_t d = 0; d < 6; ++d) differs = std::max(differs, std::abs(at_tcp[d] - expected[d]));
  EXPECT_GT(differs, 1e-5);
  fs::remove_all(dir);
}
