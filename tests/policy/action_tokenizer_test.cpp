// OpenVLA's action normalisation (BOUNDS_Q99) and 256-bin tokenizer, and dataset_statistics.json.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "spacevla/policy/action_tokenizer.hpp"
#include "spacevla/policy/dataset_statistics.hpp"

namespace sp = spacevla::policy;

namespace {

// Two keys; the gripper's mask false, dz unused (min == max) in "flat".
const char* kStats = R"({
  "spacevla_anchors": {
    "action": {"mean": [0, 0, 0, 0, 0, 0, 0.5], "std": [0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.5],
               "min": [-0.05, -0.05, -0.05, -0.25, -0.25, -0.25, 0], "max": [0.05, 0.05, 0.05, 0.25, 0.25, 0.25, 1],
               "q01": [-0.02, -0.04, -0.01, -0.1, -0.2, -0.3, 0], "q99": [0.02, 0.04, 0.03, 0.1, 0.2, 0.3, 1],
               "mask": [true, true, true, true, true, true, false]},
    "proprio": {"mean": [0], "std": [0], "min": [0], "max": [0], "q01": [0], "q99": [0]},
    "num_transitions": 17400, "num_trajectories": 120},
  "flat": {
    "action": {"mean": [0, 0, 0, 0, 0, 0, 0.5], "std": [1, 1, 0, 1, 1, 1, 0.5],
               "min": [-1, -1, 0.2, -1, -1, -1, 0], "max": [1, 1, 0.2, 1, 1, 1, 1],
               "q01": [-1, -1, 0.2, -1, -1, -1, 0], "q99": [1, 1, 0.2, 1, 1, 1, 1]},
    "num_transitions": 10, "num_trajectories": 1}
})";

std::string thrown(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(nothing thrown)";
}

}  // namespace

TEST(DatasetStatistics, ReadsOpenVlaLayout) {
  const sp::DatasetStatistics stats = sp::DatasetStatistics::parse(kStats, "stats.json");
  EXPECT_EQ(stats.keys(), (std::vector<std::string>{"flat", "spacevla_anchors"}));
  const sp::DatasetStatisticsEntry& e = stats.at("spacevla_anchors");
  EXPECT_EQ(e.num_transitions, 17400u);
  EXPECT_EQ(e.num_trajectories, 120u);
  ASSERT_EQ(e.action.dims(), 7u);
  EXPECT_DOUBLE_EQ(e.action.q99[2], 0.03);
  EXPECT_FALSE(e.action.mask[6]);
  ASSERT_TRUE(e.proprio.has_value());
  EXPECT_EQ(e.proprio->dims(), 1u);
  const sp::DatasetStatisticsEntry& flat = stats.at("flat");
  EXPECT_FALSE(flat.proprio.has_value());
  EXPECT_EQ(flat.action.mask, std::vector<bool>(7, true)) << "no mask: OpenVLA normalises every dimension";
}

TEST(DatasetStatistics, UnknownKeyIsNamed) {
  const sp::DatasetStatistics stats = sp::DatasetStatistics::parse(kStats, "stats.json");
  EXPECT_EQ(thrown([&] { stats.at("bridge_orig"); }),
            "unnorm_key 'bridge_orig' is not in stats.json (its keys: 'flat', 'spacevla_anchors')");
  EXPECT_THROW(stats.at("bridge_orig"), sp::UnknownUnnormKeyError);
  EXPECT_EQ(thrown([&] { stats.at(""); }),
            "unnorm_key is empty and stats.json holds 2 keys: name one of 'flat', 'spacevla_anchors'");
  const sp::DatasetStatistics one = sp::DatasetStatistics::parse(R"({"only": {"action": {"mean": [0], "std": [0], "min": [0],
      "max": [0], "q01": [0], "q99": [0]}, "num_transitions": 1, "num_trajectories": 1}})", "one.json");
  EXPECT_EQ(one.resolve(""), "only") << "OpenVLA's rule: an empty key selects the only entry";
}

TEST(DatasetStatistics, MalformedFilesNameFileAndField) {
  auto parse = [](const std::string& text) { return thrown([&] { sp::DatasetStatistics::parse(text, "d/dataset_statistics.json"); }); };
  EXPECT_EQ(parse("[1, 2]"), "d/dataset_statistics.json: (top level): is array, expected an object {unnorm_key: statistics}");
  EXPECT_EQ(parse("{}"), "d/dataset_statistics.json: (top level): holds no unnorm_key");
  EXPECT_EQ(parse(R"({"k": {"num_transitions": 1}})"), "d/dataset_statistics.json: [\"k\"].action: missing");
  EXPECT_EQ(parse(R"({"k": {"action": {"mean": [0, 0], "std": [0, 0], "min": [0, 0], "max": [0, 0], "q01": [0, 0], "q99": [0]},
                     "num_transitions": 1, "num_trajectories": 1}})"),
            "d/dataset_statistics.json: [\"k\"].action.q99: 1 values, expected 2 like [\"k\"].action.q01");
  EXPECT_EQ(parse(R"({"k": {"action": {"mean": [0], "std": [0], "min": [0], "max": [0], "q01": ["a"], "q99": [0]},
                     "num_transitions": 1, "num_trajectories": 1}})"),
            "d/dataset_statistics.json: [\"k\"].action.q01[0]: is string, expected a number");
  EXPECT_EQ(parse(R"({"k": {"action": {"mean": [0], "std": [0], "min": [0], "max": [0], "q01": [0], "q99": [0], "mask": [1]},
                     "num_transitions": 1, "num_trajectories": 1}})"),
            "d/dataset_statistics.json: [\"k\"].action.mask[0]: is number, expected a boolean");
  EXPECT_EQ(parse(R"({"k": {"action": {"mean": [0], "std": [0], "min": [0], "max": [0], "q01": [0], "q99": [0]},
                     "num_trajectories": 1}})"),
            "d/dataset_statistics.json: [\"k\"].num_transitions: missing");
  EXPECT_EQ(parse(R"({"k": {"action": {"mean": [0], "std": [0], "min": [0], "max": [0], "q01": [0.5], "q99": [0.1]},
                     "num_transitions": 1, "num_trajectories": 1}})"),
            "d/dataset_statistics.json: [\"k\"].action.q01[0]: is above q99[0] (0.500000 > 0.100000)");
  EXPECT_EQ(parse(R"({"k": {"action": {"mean": [0], "std": [0], "min": [0], "max": [0], "q01": [0], "q99": [0]},
                     "proprio": {"mean": [0]}, "num_transitions": 1, "num_trajectories": 1}})"),
            "d/dataset_statistics.json: [\"k\"].proprio.std: missing");
  EXPECT_EQ(parse("{\"k\": ").rfind("d/dataset_statistics.json: not JSON (", 0), 0u);
}

TEST(DatasetStatistics, LoadNamesAMissingFile) {
  EXPECT_EQ(thrown([] { sp::DatasetStatistics::load("/nonexistent/dataset_statistics.json"); }),
            "/nonexistent/dataset_statistics.json: cannot read the dataset statistics file");
  const std::filesystem::path path = std::filesystem::temp_directory_path() / "spacevla_policy_stats_test.json";
  std::ofstream(path) << kStats;
  EXPECT_EQ(sp::DatasetStatistics::load(path.string()).at("flat").num_transitions, 10u);
  std::filesystem::remove(path);
}

TEST(ActionTokenizer, BinsAsOpenVlaComputesThem) {
  const sp::ActionTokenizer tok;
  EXPECT_EQ(tok.edge(0), -1.0);
  EXPECT_EQ(tok.edge(255), 1.0);
  EXPECT_NEAR(tok.edge(1), -1.0 + 2.0 / 255.0, 1e-15);
  // numpy.digitize(x, linspace(-1, 1, 256)) - 1
  EXPECT_EQ(tok.bin(-1.0), 0);
  EXPECT_EQ(tok.bin(-2.5), 0) << "clipped to -1";
  EXPECT_EQ(tok.bin(0.0), 127);
  EXPECT_EQ(tok.bin(0.5), 191);
  EXPECT_EQ(tok.bin(0.999), 254);
  EXPECT_EQ(tok.bin(1.0), 255) << "only exactly 1.0 reaches the last index";
  EXPECT_EQ(tok.bin(7.0), 255);
  // Centres: (edge i + edge i+1) / 2; the last index decodes to the last centre.
  EXPECT_NEAR(tok.centre(0), -1.0 + 1.0 / 255.0, 1e-15);
  EXPECT_NEAR(tok.centre(127), 0.0, 1e-15);
  EXPECT_NEAR(tok.centre(191), -1.0 + 383.0 / 255.0, 1e-15);  // 0.50196...
  EXPECT_NEAR(tok.centre(254), 1.0 - 1.0 / 255.0, 1e-15);
  EXPECT_EQ(tok.centre(255), tok.centre(254));
  // Token ids at the end of a 32000-token vocabulary (Llama 2): bin 255 -> 31744, bin 0 -> 31999.
  EXPECT_EQ(sp::ActionTokenizer::token_id(255, 32000), 31744);
  EXPECT_EQ(sp::ActionTokenizer::token_id(0, 32000), 31999);
  EXPECT_EQ(sp::ActionTokenizer::bin_of_token_id(31744, 32000), 255);
}

TEST(ActionTokenizer, RoundTripWithinHalfABin) {
  const sp::ActionTokenizer tok;
  double worst = 0;
  for (int i = 0; i <= 20000; ++i) {
    const double x = -1.0 + 2.0 * i / 20000.0;
    worst = std::max(worst, std::abs(tok.centre(tok.bin(x)) - x));
  }
  EXPECT_LE(worst, sp::ActionTokenizer::kHalfBinWidth + 1e-12);
  EXPECT_GT(worst, 0.9 * sp::ActionTokenizer::kHalfBinWidth) << "the bound is tight (edges decode half a bin away)";
}

TEST(ActionNormalizer, BoundsQ99ClipsAndLeavesTheGripper) {
  const sp::DatasetStatistics stats = sp::DatasetStatistics::parse(kStats, "stats.json");
  const sp::ActionNormalizer norm(stats.at("spacevla_anchors").action);
  const sp::Action a{0.0, 0.04, 0.01, -0.1, 0.05, 0.3, 0.8};
  const sp::Action n = norm.normalize(a);
  EXPECT_NEAR(n[0], 0.0, 1e-6);        // the middle of [-0.02, 0.02]
  EXPECT_NEAR(n[1], 1.0, 1e-6);        // q99
  EXPECT_NEAR(n[2], 0.0, 1e-6);        // middle of [-0.01, 0.03]
  EXPECT_NEAR(n[3], -1.0, 1e-6);       // q01
  EXPECT_NEAR(n[4], 0.25, 1e-6);
  EXPECT_NEAR(n[5], 1.0, 1e-6);
  EXPECT_EQ(n[6], 0.8) << "mask false: the gripper is not normalised";
  // Beyond q01 / q99: clipped (OpenVLA loses rare large deltas this way).
  const sp::Action big = norm.normalize({0.05, -0.05, 0.2, 0.25, -0.25, -0.3, 0.0});
  EXPECT_EQ(big[0], 1.0);
  EXPECT_EQ(big[1], -1.0);
  EXPECT_EQ(big[2], 1.0);
  EXPECT_EQ(big[3], 1.0);
  EXPECT_EQ(big[4], -1.0);
  EXPECT_NEAR(big[5], -1.0, 1e-6);
  EXPECT_EQ(big[6], 0.0);
  const sp::Action back = norm.unnormalize(big);
  EXPECT_NEAR(back[0], 0.02, 1e-12) << "un-normalised to q99, not the original 0.05";
  EXPECT_NEAR(back[1], -0.04, 1e-12);
  EXPECT_EQ(back[6], 0.0);
}

TEST(ActionNormalizer, UnusedDimensionsNormaliseToZero) {
  const sp::DatasetStatistics stats = sp::DatasetStatistics::parse(kStats, "stats.json");
  const sp::ActionNormalizer norm(stats.at("flat").action);
  const sp::Action n = norm.normalize({0.5, 0, 0.2, 0, 0, 0, 0.5});
  EXPECT_EQ(n[2], 0.0) << "min == max";
  EXPECT_NEAR(n[0], 0.5, 1e-6);
  EXPECT_NEAR(n[6], 0.0, 1e-6) << "this entry has no mask: even the gripper is normalised";
}

TEST(ActionNormalizer, FullRoundTripWithinHalfABinOfTheRange) {
  const sp::DatasetStatistics stats = sp::DatasetStatistics::parse(kStats, "stats.json");
  const sp::NormStatistics& s = stats.at("spacevla_anchors").action;
  const sp::ActionNormalizer norm(s);
  const sp::ActionTokenizer tok;
  for (int i = 0; i <= 100; ++i) {
    const double t = i / 100.0;
    sp::Action a{};
    for (std::size_t d = 0; d < 6; ++d) a[d] = s.q01[d] + t * (s.q99[d] - s.q01[d]);
    a[6] = t;
    const sp::Action back = norm.unnormalize(tok.decode(tok.encode(norm.normalize(a))));
    for (std::size_t d = 0; d < 6; ++d)
      EXPECT_LE(std::abs(back[d] - a[d]), sp::ActionTokenizer::kHalfBinWidth * 0.5 * (s.q99[d] - s.q01[d]) + 1e-9)
          << "dim " << d << " at t " << t;
    EXPECT_LE(std::abs(back[6] - a[6]), sp::ActionTokenizer::kHalfBinWidth + 1e-12) << "gripper tokenized raw";
  }
  EXPECT_THROW(sp::ActionNormalizer(stats.at("spacevla_anchors").proprio.value()), std::invalid_argument);
}
