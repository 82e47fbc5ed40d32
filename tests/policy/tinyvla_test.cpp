// tinyvla: the network's decoding matches OpenVLA's bins, the mixture head reaches sharp and saturated
// targets, the keypoint loss puts keypoint 0 on a mark (shifted images included), the vocabulary and
// checkpoints round-trip, bad checkpoints and inputs are named, the policy's temporal ensemble is the
// documented mean, and the tool's orientation can be withheld from the proprioception (and only it).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>

#include "spacevla/policy/action_tokenizer.hpp"
#include "spacevla/tinyvla/checkpoint.hpp"
#include "spacevla/tinyvla/tensors.hpp"
#include "spacevla/tinyvla/tinyvla_policy.hpp"
#include "spacevla/tinyvla/trainer.hpp"
#include "tinyvla_fixtures.hpp"

namespace fs = std::filesystem;
using namespace spacevla;
using namespace spacevla::tinyvla;
using namespace spacevla::tinyvla::testing;

namespace {

policy::PolicyInput input_with(uint8_t shade, int step, const std::string& episode) {
  policy::PolicyInput in;
  in.rgb_marked = cv::Mat3b(48, 64, cv::Vec3b(shade, 100, 255 - shade));
  in.instruction = "Pick up the object by the green region";
  in.robot = policy::RobotState{};
  in.robot->T_world_tcp.translation() = Eigen::Vector3d(0.3, 0.1, 0.2);
  in.episode_id = episode;
  in.step_index = step;
  return in;
}

// A dataset with no episodes yet, under the fixtures' statistics (key "test_key").
LoadedDataset synthetic_dataset() {
  LoadedDataset data;
  data.unnorm_key = "test_key";
  data.statistics_json = statistics_json("test_key");
  data.statistics = policy::DatasetStatistics::parse(data.statistics_json, "test");
  return data;
}

fs::path temp_dir(const std::string& name) {
  fs::path p = fs::temp_directory_path() / ("tinyvla_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p;
}

}  // namespace

TEST(TinyVlaBins, CentresAreOpenVlasAndExpectationDecodes) {
  const auto centres = bin_centres();
  ASSERT_EQ(centres.size(0), kBinCentres);
  policy::ActionTokenizer tok;
  for (int i : {0, 1, 127, 200, 254}) EXPECT_NEAR(centres[i].item<float>(), tok.centre(i), 1e-6) << i;
  // A sharp distribution on one bin decodes to that bin's centre.
  auto logits = torch::full({kBinCentres}, -50.0f);
  logits[100] = 50.0f;
  EXPECT_NEAR(decode_expectation(logits).item<float>(), tok.centre(100), 1e-5);
}

TEST(TinyVlaBins, GaussianTargetsAreNormalisedAndPeakAtTheValue) {
  auto v = torch::tensor({-1.0f, -0.3f, 0.0f, 0.77f, 1.0f});
  auto t = gaussian_bin_targets(v, 1.5);
  ASSERT_EQ(t.size(1), kBinCentres);
  policy::ActionTokenizer tok;
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(t[i].sum().item<float>(), 1.0f, 1e-5);
    const int peak = static_cast<int>(t[i].argmax().item<int64_t>());
    EXPECT_NEAR(tok.centre(peak), v[i].item<float>(), 1.0 / 255.0 + 1e-6) << i;
  }
  auto one_hot = gaussian_bin_targets(torch::tensor({0.5f}), 0.0);
  EXPECT_FLOAT_EQ(one_hot.max().item<float>(), 1.0f);
}

TEST(TinyVlaNet, OutputShapeAndKeypointsInRange) {
  Checkpoint ck = small_checkpoint();
  auto images = torch::rand({2, 3, 32, 32});
  auto proprio = torch::zeros({2, kProprioDims});
  auto words = torch::zeros({2, 32}, torch::kInt64);
  words[0][0] = 2;
  auto logits = ck.net->forward(images, proprio, words);
  EXPECT_EQ(logits.sizes(), (std::vector<int64_t>{2, 3, kActionDims, kBinCentres}));
  const auto kp = ck.net->last_keypoints();
  EXPECT_EQ(kp.sizes(), (std::vector<int64_t>{2, 4, 2}));
  EXPECT_LE(kp.abs().max().item<float>(), 1.0f);
}

TEST(TinyVlaMarks, PixelCentresMapToImageNormalisedCoordinates) {
  EXPECT_DOUBLE_EQ(keypoint_xy_of_pixel(111.5, 224), 0.0);  // the centre of an even-sized image
  EXPECT_DOUBLE_EQ(keypoint_xy_of_pixel(-0.5, 224), -1.0);  // the left edge
  EXPECT_DOUBLE_EQ(keypoint_xy_of_pixel(223.5, 224), 1.0);
  KeypointTargets m = no_keypoint_targets();
  set_mark(&m, true, 55.5, 167.5, 26, 224, 224);
  EXPECT_FLOAT_EQ(m[0], -0.5f);
  EXPECT_FLOAT_EQ(m[1], 0.5f);
  EXPECT_TRUE(std::isnan(m[2]) && std::isnan(m[3]));
  set_mark(&m, false, 10, 10, 0, 224, 224);  // no visible pixel: not a target
  EXPECT_TRUE(std::isnan(m[2]));
  set_mark(&m, false, -30, 10, 5, 224, 224);  // centre off-image
  EXPECT_TRUE(std::isnan(m[2]));
  // The TCP's target: its projection (a camera at the origin looking along +z, f = 100 px).
  projection::Camera camera;
  camera.intrinsics = {200, 100, 100.0, 100.0, 99.5, 49.5};
  set_tcp(&m, camera, Eigen::Vector3d(0.5, 0.0, 1.0));  // u = 149.5, v = 49.5
  EXPECT_FLOAT_EQ(m[4], 0.5f);
  EXPECT_FLOAT_EQ(m[5], 0.0f);
  KeypointTargets behind = no_keypoint_targets();
  set_tcp(&behind, camera, Eigen::Vector3d(0.0, 0.0, -1.0));
  EXPECT_TRUE(std::isnan(behind[4]) && std::isnan(behind[5]));
}

TEST(TinyVlaNet, MixtureHeadReachesSharpAndSaturatedTargets) {
  // The head alone (a fixed input) fitted to a saturated value (+1: the expert's full step), an
  // interior one and the gripper's 0: each decodes to within a tenth of a bin width's worth of error
  // per 10 bins, and the distribution is sharp (cross-entropy near the target's own entropy).
  Checkpoint ck = small_checkpoint(7);
  auto images = torch::rand({1, 3, 32, 32});
  auto proprio = torch::zeros({1, kProprioDims});
  auto words = torch::zeros({1, 32}, torch::kInt64);
  auto targets = torch::tensor({1.0f, 0.37f, -0.8f, 0.0f, -1.0f, 0.05f, 0.0f}).view({1, 1, 7}).expand({1, 3, 7});
  const auto soft = gaussian_bin_targets(targets, 1.5);
  const double entropy = -(soft * torch::log(soft.clamp_min(1e-12))).sum(-1).mean().item<double>();
  torch::optim::Adam opt(ck.net->parameters(), torch::optim::AdamOptions(3e-3));
  double ce = 0;
  for (int step = 0; step < 400; ++step) {
    auto loss = -(soft * ck.net->forward(images, proprio, words)).sum(-1).mean();
    opt.zero_grad();
    loss.backward();
    opt.step();
    ce = loss.item<double>();
  }
  torch::NoGradGuard no_grad;
  const auto decoded = decode_expectation(ck.net->forward(images, proprio, words));
  const double max_error = (decoded - targets).abs().max().item<double>();
  EXPECT_LT(max_error, 0.02) << decoded;  // 2.5 bins
  EXPECT_LT(ce, entropy + 0.3) << "entropy " << entropy;
}

TEST(TinyVlaTrainer, KeypointLossPutsKeypointZeroOnTheMark) {
  // Frames with a green 3 x 3 mark at a random place; the keypoint loss alone (constant action labels)
  // must teach keypoint 0 to find it on held-out frames, with the ±2 px shift augmentation on (its
  // targets move with the image) — to within 1.5 px, from the ~8 px of an untrained network.
  LoadedDataset data = synthetic_dataset();
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> where(3, 28);
  for (int e = 0; e < 12; ++e) {
    EpisodeFrames ep;
    ep.name = "synthetic-" + std::to_string(e);
    ep.instruction = "Pick up the object by the green region";
    ep.train = e < 10;
    for (int t = 0; t < 40; ++t) {
      cv::Mat3b img(32, 32, cv::Vec3b(120, 110, 100));
      const int u = where(rng), v = where(rng);
      img(cv::Rect(u - 1, v - 1, 3, 3)).setTo(cv::Vec3b(40, 220, 40));
      ep.images.push_back(img);
      ep.proprio.push_back(Proprio{});
      ep.labels.push_back(policy::Action{0, 0, 0, 0, 0, 0, 1});
      ep.stages.push_back(policy::TaskStage::kPreGrasp);
      KeypointTargets m = no_keypoint_targets();
      set_mark(&m, true, u, v, 9, 32, 32);
      ep.keypoint_targets.push_back(m);
    }
    data.episodes.push_back(std::move(ep));
  }
  TinyVlaConfig c = small_checkpoint().config;
  Trainer trainer(c, std::move(data), 11);
  const double before = trainer.validate().grasp_mark_error_px;
  TrainOptions o;
  o.epochs = 40;
  o.batch = 32;
  o.learning_rate = 3e-3;
  o.keypoint_weight = 5.0;
  o.shift_px = 2;
  trainer.train(o);
  const EpochRecord after = trainer.validate();
  EXPECT_GT(before, 4.0);
  EXPECT_LT(after.grasp_mark_error_px, 1.5) << "before " << before;
  EXPECT_EQ(after.place_mark_error_px, -1);  // no frame shows a place mark
}

// Trains the small network on 8 episodes of one state (the same frame, the gripper at `opening`:
// open by default) whose label at step t is label(t), with `tune` applied to the options, and
// decodes that state's chunk[0] by expectation (normalised units; the gripper raw).
namespace {
LoadedDataset one_state_dataset(const std::function<policy::Action(int)>& label, float opening = 1.0f) {
  LoadedDataset data = synthetic_dataset();
  for (int e = 0; e < 8; ++e) {
    EpisodeFrames ep;
    ep.name = "synthetic-" + std::to_string(e);
    ep.instruction = "Pick up the object by the green region";
    ep.train = e < 7;
    for (int t = 0; t < 40; ++t) {
      ep.images.push_back(cv::Mat3b(32, 32, cv::Vec3b(120, 110, 100)));
      Proprio p{};
      p[kProprioGripper] = opening;  // the same in every frame
      ep.proprio.push_back(p);
      ep.labels.push_back(label(t));
      ep.stages.push_back(policy::TaskStage::kPreGrasp);
      ep.keypoint_targets.push_back(no_keypoint_targets());
    }
    data.episodes.push_back(std::move(ep));
  }
  return data;
}

torch::Tensor decoded_on_one_state(const std::function<policy::Action(int)>& label,
                                   const std::function<void(TrainOptions&)>& tune, float opening = 1.0f) {
  Trainer trainer(small_checkpoint().config, one_state_dataset(label, opening), 5);
  TrainOptions o;
  o.epochs = 15;
  o.batch = 32;
  o.learning_rate = 3e-3;
  o.final_learning_rate = 1e-3;
  o.keypoint_weight = 0;
  o.shift_px = 0;
  tune(o);
  trainer.train(o);
  trainer.net()->eval();
  torch::NoGradGuard no_grad;
  // The training frames' exact input.
  auto image_u8 = torch::empty({1, 3, 32, 32}, torch::kUInt8);
  put_image(cv::Mat3b(32, 32, cv::Vec3b(120, 110, 100)), 0, image_u8);
  Proprio raw{};
  raw[kProprioGripper] = opening;
  Proprio n = trainer.checkpoint().proprio.apply(raw);
  auto words = trainer.checkpoint().vocab.encode("Pick up the object by the green region");
  const auto logits = trainer.net()->forward(
      to_float_image(image_u8), torch::from_blob(n.data(), {1, kProprioDims}).clone(),
      torch::from_blob(words.data(), {1, static_cast<int64_t>(words.size())}, torch::kInt64).clone());
  return decode_expectation(logits)[0][0];
}
}  // namespace

// --budget-min follows the clock: the call ends after the step that spends the budget, and the epoch
// it ends in is validated as the call's last (where train's closed-loop check runs). A budget of 60 us
// is spent by the first step (one forward and backward take milliseconds); the speed estimate it
// replaced still ran 31 steps, 4 epochs here.
TEST(TinyVlaTrainer, ABudgetEndsTheCallAfterTheStepThatSpendsIt) {
  Trainer trainer(small_checkpoint().config, one_state_dataset([](int) { return policy::Action{}; }), 5);
  TrainOptions o;
  o.epochs = 15;
  o.batch = 32;
  o.keypoint_weight = 0;
  o.budget_minutes = 1e-6;
  std::vector<EpochRecord> records;
  trainer.train(o, [&](EpochRecord& r) { records.push_back(r); });
  ASSERT_EQ(records.size(), 1u);
  EXPECT_TRUE(records[0].last_of_call);
  EXPECT_GT(records[0].train_loss, 0.0);  // it trained: one step
}

// --gripper-change-weight: where the same state (gripper open) is labelled "open" 3 times in 4 and
// "close" once, the plain loss's best gripper is 0.75 open; with the close-from-open labels weighted
// 8x it is 3 / (3 + 8) = 0.27, so the snapped command flips to "close". The weight moves exactly the
// frames whose label changes the gripper's state.
TEST(TinyVlaTrainer, GripperChangeWeightMovesTheCloseDecision) {
  auto decoded_gripper = [](double weight) {
    const auto a = decoded_on_one_state([](int t) { return policy::Action{0, 0, 0, 0, 0, 0, t % 4 == 0 ? 0.0 : 1.0}; },
                                        [&](TrainOptions& o) { o.gripper_change_weight = weight; });
    return a[policy::kGripper].item<float>();
  };
  const float plain = decoded_gripper(1.0), weighted = decoded_gripper(8.0);
  std::printf("decoded gripper: plain %.3f, change-weighted %.3f\n", plain, weighted);
  // 15 epochs get near the optima (measured: 0.64 and 0.24); the asserts are their sides of the
  // 0.5 snap, with room for another CPU's float kernels.
  EXPECT_GT(plain, 0.55f);     // snapped: open
  EXPECT_LT(weighted, 0.40f);  // snapped: close
  EXPECT_GT(plain - weighted, 0.25f);
}

// The release of a wide grip is a change too: closed on the thermos the gripper reads 0.70 of its
// opening. Where that state is labelled "stay closed" 3 times in 4 and "open" once, the plain loss's
// best gripper is 0.25 (closed); with the release weighted 8x it is 8 / (8 + 3) = 0.73, so the
// snapped command flips to "open". Read at 0.5 (the rule before), the state was "open": the weight
// went to the stay-closed labels instead, 1 / (1 + 24) = 0.04, and the release was never learnt.
TEST(TinyVlaTrainer, GripperChangeWeightMovesTheReleaseOfAWideGrip) {
  EXPECT_FALSE(label_changes_gripper(0.0, 0.70));  // holding the thermos: no change
  EXPECT_TRUE(label_changes_gripper(1.0, 0.70));   // its release
  EXPECT_TRUE(label_changes_gripper(1.0, 0.13));   // a mug handle's release
  EXPECT_TRUE(label_changes_gripper(0.0, 1.0));    // the close
  EXPECT_FALSE(label_changes_gripper(1.0, 1.0));   // open, staying open
  auto decoded_gripper = [](double weight) {
    const auto a = decoded_on_one_state([](int t) { return policy::Action{0, 0, 0, 0, 0, 0, t % 4 == 0 ? 1.0 : 0.0}; },
                                        [&](TrainOptions& o) { o.gripper_change_weight = weight; }, 0.70f);
    return a[policy::kGripper].item<float>();
  };
  const float plain = decoded_gripper(1.0), weighted = decoded_gripper(8.0);
  std::printf("decoded gripper, held at 0.70: plain %.3f, change-weighted %.3f\n", plain, weighted);
  // Measured 0.210 and 0.657 after 15 epochs; the asserts are their sides of the 0.5 snap.
  EXPECT_LT(plain, 0.40f);     // snapped: stay closed
  EXPECT_GT(weighted, 0.55f);  // snapped: release
  EXPECT_GT(weighted - plain, 0.25f);
}

// --tilt-weight: where the same state is labelled "tilt" (roll and yaw at 0.06 rad, the expert's
// per-step limit) once in 4 frames and "no turn" otherwise, the plain loss's best roll is a quarter
// of the tilt (normalised: 0.6 -> 0.15); with the tilting labels' roll and pitch weighted 8x it is
// 8 / (8 + 3) of it (0.44). Yaw is not a tilt: its weight, and so its decoded value, stays.
TEST(TinyVlaTrainer, TiltWeightMovesOnlyTheTiltingRollAndPitch) {
  auto decoded = [](double weight) {
    const auto a = decoded_on_one_state(
        [](int t) {
          const double turn = t % 4 == 0 ? 0.06 : 0.0;
          return policy::Action{0, 0, 0, turn, 0, turn, 1.0};
        },
        [&](TrainOptions& o) { o.tilt_weight = weight; });
    return std::pair<float, float>{a[policy::kDroll].item<float>(), a[policy::kDyaw].item<float>()};
  };
  const auto [plain_roll, plain_yaw] = decoded(1.0);
  const auto [weighted_roll, weighted_yaw] = decoded(8.0);
  std::printf("decoded (normalised) roll: plain %.3f, tilt-weighted %.3f; yaw %.3f, %.3f\n", plain_roll, weighted_roll,
              plain_yaw, weighted_yaw);
  // Measured 0.146 and 0.433 (theory 0.15, 0.44); yaw 0.149 and 0.154.
  EXPECT_LT(plain_roll, 0.28f);
  EXPECT_GT(weighted_roll, 0.30f);
  EXPECT_GT(weighted_roll - plain_roll, 0.12f);
  EXPECT_LT(std::abs(weighted_yaw - plain_yaw), 0.08f);  // yaw is not a tilt: unweighted in both
}

TEST(InstructionVocab, WordsUnknownWordsAndRoundTrip) {
  InstructionVocab v;
  v.add("Pick up the object by the GREEN region.");
  EXPECT_EQ(InstructionVocab::split_words("Pick up, the  object!"), (std::vector<std::string>{"pick", "up", "the", "object"}));
  const auto ids = v.encode("pick the purple region");
  ASSERT_EQ(ids.size(), InstructionVocab::kMaxWords);
  EXPECT_GE(ids[0], 2);
  EXPECT_EQ(ids[2], InstructionVocab::kUnknown);  // "purple"
  EXPECT_EQ(ids[4], InstructionVocab::kPad);
  const InstructionVocab back = InstructionVocab::from_json(v.to_json());
  EXPECT_EQ(back.encode("pick the purple region"), ids);
  EXPECT_THROW(InstructionVocab::from_json(nlohmann::json{{"a", 2}, {"b", 2}}), std::invalid_argument);
  EXPECT_THROW(InstructionVocab::from_json(nlohmann::json{{"a", 0}}), std::invalid_argument);
}

TEST(TinyVlaCheckpoint, RoundTripGivesTheSameActions) {
  const fs::path dir = temp_dir("roundtrip");
  Checkpoint ck = small_checkpoint(3);
  save_checkpoint(ck, dir.string());
  ASSERT_TRUE(fs::exists(dir / "weights.pt"));
  TinyVlaPolicyOptions no_ensemble;
  no_ensemble.temporal_ensemble = false;
  TinyVlaPolicy a(std::move(ck), no_ensemble);
  TinyVlaPolicy b(dir.string(), no_ensemble);
  const auto in = input_with(40, 0, "");
  const auto oa = a.predict(in), ob = b.predict(in);
  for (std::size_t d = 0; d < policy::kActionSize; ++d) EXPECT_DOUBLE_EQ(oa.action[d], ob.action[d]) << d;
  EXPECT_EQ(ob.chunk.size(), 3u);
  EXPECT_TRUE(policy::action_error(ob.action).empty());
  EXPECT_TRUE(ob.action[policy::kGripper] == 0.0 || ob.action[policy::kGripper] == 1.0);
  fs::remove_all(dir);
}

TEST(TinyVlaCheckpoint, BadFoldersAreNamed) {
  const fs::path dir = temp_dir("bad");
  try {
    load_checkpoint(dir.string());
    FAIL() << "loaded a missing checkpoint";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("tinyvla.json"), std::string::npos) << e.what();
  }
  save_checkpoint(small_checkpoint(), dir.string());
  {  // a vocabulary that does not match the config
    std::ifstream in(dir / "tinyvla.json");
    nlohmann::json j = nlohmann::json::parse(in);
    j["config"]["vocab_size"] = 99;
    std::ofstream(dir / "tinyvla.json") << j.dump();
  }
  try {
    load_checkpoint(dir.string());
    FAIL() << "loaded an inconsistent checkpoint";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("vocab_size"), std::string::npos) << e.what();
  }
  save_checkpoint(small_checkpoint(), dir.string());
  { std::ofstream(dir / "weights.pt", std::ios::trunc) << "truncated"; }
  try {
    load_checkpoint(dir.string());
    FAIL() << "loaded truncated weights";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("weights.pt"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

TEST(TinyVlaPolicy, BadInputsNameTheField) {
  TinyVlaPolicy p(small_checkpoint(), {});
  auto expect_invalid = [&](policy::PolicyInput in, const std::string& field) {
    try {
      p.predict(in);
      FAIL() << "accepted a bad " << field;
    } catch (const policy::PolicyError& e) {
      EXPECT_EQ(e.code(), policy::PolicyErrorCode::kInvalidArgument);
      EXPECT_EQ(std::string(e.what()).rfind(field, 0), 0u) << e.what();
    }
  };
  auto in = input_with(10, 0, "e");
  in.rgb_marked = cv::Mat3b();
  expect_invalid(in, "image");
  in = input_with(10, 0, "e");
  in.instruction.clear();
  expect_invalid(in, "instruction");
  in = input_with(10, 0, "e");
  in.robot.reset();
  expect_invalid(in, "robot");
  in = input_with(10, 0, "e");
  in.unnorm_key = "bridge_orig";
  expect_invalid(in, "unnorm_key");
}

TEST(TinyVlaPolicy, TemporalEnsembleIsTheWeightedMeanOfOverlappingChunks) {
  TinyVlaPolicyOptions off;
  off.temporal_ensemble = false;
  TinyVlaPolicy plain(small_checkpoint(5), off);
  TinyVlaPolicyOptions on;
  on.ensemble_decay = 0.5;
  TinyVlaPolicy ensembled(small_checkpoint(5), on);
  const auto in0 = input_with(20, 0, "ep"), in1 = input_with(220, 1, "ep");
  const auto c0 = plain.predict(in0).chunk, c1 = plain.predict(in1).chunk;
  const auto e0 = ensembled.predict(in0);
  const auto e1 = ensembled.predict(in1);
  for (std::size_t d = 0; d < 6; ++d) {
    EXPECT_NEAR(e0.action[d], c0[0][d], 1e-9);
    // Un-normalisation is affine per dimension, so the mean commutes with it.
    const double w = std::exp(-0.5);
    EXPECT_NEAR(e1.action[d], (c1[0][d] + w * c0[1][d]) / (1 + w), 1e-7) << d;
  }
  // A gap in the steps (or another episode) starts afresh: no ensemble.
  const auto e5 = ensembled.predict(input_with(220, 5, "ep"));
  for (std::size_t d = 0; d < 6; ++d) EXPECT_NEAR(e5.action[d], c1[0][d], 1e-9);
}

namespace {
Checkpoint with_depth(Checkpoint ck) {
  ck.config.use_depth = true;
  ck.config.tan_half_fov_x = 0.4142;
  ck.config.tan_half_fov_y = 0.3;
  ck.net = TinyVlaNet(ck.config);
  return ck;
}
}  // namespace

// A network without depth grown into one with it computes the same actions, whatever the depth says,
// until training moves the new weights; and the grown one does read depth once they are non-zero.
TEST(TinyVlaDepth, AGrownNetworkStartsAsItsCheckpoint) {
  Checkpoint plain = small_checkpoint(5);
  Checkpoint deep = with_depth(small_checkpoint(6));
  grow_weights(plain.net, deep.net);
  plain.net->eval();
  deep.net->eval();
  torch::manual_seed(9);
  const auto images = torch::rand({2, 3, 32, 32});
  const auto depth = 0.6 + torch::rand({2, 1, 32, 32});
  const auto proprio = torch::randn({2, kProprioDims});
  const auto words = torch::ones({2, 4}, torch::kInt64);
  torch::NoGradGuard no_grad;
  const auto a = plain.net->forward(images, proprio, words);
  const auto b = deep.net->forward(images, depth, proprio, words);
  EXPECT_LT((a - b).abs().max().item<float>(), 1e-5f);
  // Without depth a depth network refuses.
  EXPECT_THROW(deep.net->forward(images, proprio, words), std::invalid_argument);
  // Once the depth weights move, depth changes the output.
  for (auto& p : deep.net->named_parameters())
    if (p.key() == "encoder.0.weight") p.value().narrow(1, 5, 1).fill_(0.05);
  const auto c = deep.net->forward(images, depth, proprio, words);
  const auto d = deep.net->forward(images, depth + 0.3, proprio, words);
  EXPECT_GT((c - d).abs().max().item<float>(), 1e-4f);
  // A network that does not fit is named.
  Checkpoint wider = small_checkpoint(7);
  wider.config.hidden = 16;
  wider.net = TinyVlaNet(wider.config);
  try {
    grow_weights(plain.net, wider.net);
    FAIL() << "grew into a narrower network";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("larger"), std::string::npos) << e.what();
  }
}

// Each keypoint's 3D point is its ray times the depth: on a plane facing the camera at 1.2 m, z is
// 1.2 m and x / z, y / z are the keypoint's image-normalised position times tan(half fov).
TEST(TinyVlaDepth, KeypointPointsAreTheirRaysTimesTheDepth) {
  Checkpoint deep = with_depth(small_checkpoint(8));
  deep.net->eval();
  torch::NoGradGuard no_grad;
  const auto images = torch::rand({1, 3, 32, 32});
  deep.net->forward(images, torch::full({1, 1, 32, 32}, 1.2), torch::zeros({1, kProprioDims}),
                    torch::ones({1, 4}, torch::kInt64));
  const auto xy = deep.net->last_keypoints();
  const auto p = deep.net->last_points_cam();
  ASSERT_EQ(p.size(1), deep.config.keypoints);
  for (int k = 0; k < deep.config.keypoints; ++k) {
    EXPECT_NEAR(p[0][k][2].item<float>(), 1.2f, 1e-5f) << k;
    EXPECT_NEAR(p[0][k][0].item<float>(), xy[0][k][0].item<float>() * 0.4142f * 1.2f, 1e-5f) << k;
    EXPECT_NEAR(p[0][k][1].item<float>(), xy[0][k][1].item<float>() * 0.3f * 1.2f, 1e-5f) << k;
  }
}

TEST(TinyVlaDepth, CheckpointRoundTripsAndThePolicyWantsDepth) {
  const fs::path dir = temp_dir("depth");
  save_checkpoint(with_depth(small_checkpoint(4)), dir.string());
  const Checkpoint back = load_checkpoint(dir.string());
  EXPECT_TRUE(back.config.use_depth);
  EXPECT_DOUBLE_EQ(back.config.tan_half_fov_x, 0.4142);
  EXPECT_DOUBLE_EQ(back.config.tan_half_fov_y, 0.3);
  TinyVlaPolicy p(dir.string(), {});
  EXPECT_TRUE(p.wants_depth());
  EXPECT_FALSE(TinyVlaPolicy(small_checkpoint(), {}).wants_depth());
  auto in = input_with(10, 0, "e");
  for (const cv::Mat1f& depth : {cv::Mat1f(), cv::Mat1f(4, 4, 1.0f)}) {
    in.depth_m = depth;
    try {
      p.predict(in);
      FAIL() << "accepted a bad depth " << depth.cols;
    } catch (const policy::PolicyError& e) {
      EXPECT_EQ(e.code(), policy::PolicyErrorCode::kInvalidArgument);
      EXPECT_EQ(std::string(e.what()).rfind("depth", 0), 0u) << e.what();
    }
  }
  // The frame's size with +inf where nothing was hit (the renderer's convention): an action.
  in.depth_m = cv::Mat1f(in.rgb_marked.size(), 0.9f);
  in.depth_m(0, 0) = std::numeric_limits<float>::infinity();
  EXPECT_TRUE(policy::action_error(p.predict(in).action).empty());
  fs::remove_all(dir);
}

namespace {
Checkpoint without_orientation(uint64_t seed) {
  Checkpoint ck = small_checkpoint(seed);
  ck.config.proprio_orientation = false;
  torch::manual_seed(seed);
  ck.net = TinyVlaNet(ck.config);
  return ck;
}
}  // namespace

TEST(TinyVlaProprio, WithoutOrientationOnlyTheToolsRotationIsWithheld) {
  Checkpoint off = without_orientation(7);
  Checkpoint on = small_checkpoint(7);  // the same weights: the option adds no parameter
  torch::manual_seed(11);
  const auto images = torch::rand({2, 3, 32, 32});
  const auto words = torch::ones({2, 4}, torch::kInt64);
  const auto base = torch::randn({2, kProprioDims});
  auto rotated = base.clone();
  rotated.narrow(1, kProprioRotationFirst, kProprioRotationDims).add_(torch::randn({2, kProprioRotationDims}));
  torch::NoGradGuard no_grad;
  for (const auto& a : on.net->named_parameters())
    EXPECT_TRUE(torch::equal(a.value(), off.net->named_parameters()[a.key()])) << a.key();
  auto out = [&](Checkpoint& ck, const torch::Tensor& proprio) { return ck.net->forward(images, proprio, words); };
  // Off: a different tool orientation gives exactly the same actions...
  EXPECT_TRUE(torch::equal(out(off, base), out(off, rotated)));
  // ...while the position, the gripper and the stage still reach them.
  for (int i : {0, 1, 2, kProprioGripper, kProprioDims - 1}) {
    auto moved = base.clone();
    moved.select(1, i).add_(1.0);
    EXPECT_GT((out(off, base) - out(off, moved)).abs().max().item<float>(), 1e-6f) << "proprio " << i;
  }
  // On (the default), the orientation reaches them.
  EXPECT_GT((out(on, base) - out(on, rotated)).abs().max().item<float>(), 1e-6f);
  // Without proprioception there is nothing to withhold: refused by name.
  TinyVlaConfig bad = off.config;
  bad.use_proprio = false;
  try {
    TinyVlaNet net(bad);
    FAIL() << "built a network withholding the orientation of no proprioception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("proprio_orientation"), std::string::npos) << e.what();
  }
}

TEST(TinyVlaProprio, TheOptionRoundTripsAndOldCheckpointsKeepTheirForm) {
  EXPECT_FALSE(config_to_json(small_checkpoint().config).contains("proprio_orientation"));
  EXPECT_TRUE(config_from_json(config_to_json(small_checkpoint().config)).proprio_orientation);
  const fs::path dir = temp_dir("orientation");
  save_checkpoint(without_orientation(3), dir.string());
  std::ifstream f(dir / "tinyvla.json");
  const auto j = nlohmann::json::parse(f);
  EXPECT_EQ(j.at("config").at("proprio_orientation"), false);
  Checkpoint back = load_checkpoint(dir.string());
  EXPECT_FALSE(back.config.proprio_orientation);
  // The served policy withholds it too: two tool orientations, one action.
  TinyVlaPolicyOptions no_ensemble;
  no_ensemble.temporal_ensemble = false;
  TinyVlaPolicy p(std::move(back), no_ensemble);
  auto a = input_with(40, 0, ""), b = a;
  b.robot->T_world_tcp.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  const auto oa = p.predict(a), ob = p.predict(b);
  for (std::size_t d = 0; d < policy::kActionSize; ++d) EXPECT_DOUBLE_EQ(oa.action[d], ob.action[d]) << d;
  fs::remove_all(dir);
}
