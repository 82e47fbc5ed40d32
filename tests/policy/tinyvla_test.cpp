// tinyvla: the network's decoding matches OpenVLA's bins, the vocabulary and checkpoints round-trip,
// bad checkpoints and inputs are named, and the policy's temporal ensemble is the documented mean.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "spacevla/policy/action_tokenizer.hpp"
#include "spacevla/tinyvla/checkpoint.hpp"
#include "spacevla/tinyvla/tinyvla_policy.hpp"

namespace fs = std::filesystem;
using namespace spacevla;
using namespace spacevla::tinyvla;

namespace {

// OpenVLA-layout statistics for one key (translation q01/q99 +-1 cm, rotations +-0.1 rad).
std::string statistics_json(const std::string& key) {
  nlohmann::json action = {{"mean", {0, 0, 0, 0, 0, 0, 0.5}}, {"std", {1, 1, 1, 1, 1, 1, 0.5}},
                           {"min", {-0.02, -0.02, -0.02, -0.2, -0.2, -0.2, 0}}, {"max", {0.02, 0.02, 0.02, 0.2, 0.2, 0.2, 1}},
                           {"q01", {-0.01, -0.01, -0.01, -0.1, -0.1, -0.1, 0}}, {"q99", {0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 1}},
                           {"mask", {true, true, true, true, true, true, false}}};
  return nlohmann::json{{key, {{"action", action}, {"num_transitions", 10}, {"num_trajectories", 1}}}}.dump();
}

Checkpoint small_checkpoint(uint64_t seed = 1) {
  torch::manual_seed(seed);
  Checkpoint ck;
  ck.config.image_size = 32;
  ck.config.channels1 = 8;
  ck.config.channels2 = 8;
  ck.config.channels3 = 16;
  ck.config.keypoints = 4;
  ck.config.chunk = 3;
  ck.config.hidden = 32;
  ck.config.bin_embed = 8;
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
