// scripts/train_policy.sh, the one command from nothing to a measured policy, run as a user runs
// it (on the built tree, tiny counts): two collects, their union, a from-scratch train and a second
// call from its checkpoint, a closed-loop rollout, and a summary whose figures are the ones its
// parts wrote. Bad options are refused before anything is written.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json read_json(const fs::path& p) {
  std::ifstream in(p);
  EXPECT_TRUE(in.good()) << p;
  json j;
  in >> j;
  return j;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Runs the script with `args`, its output into `log`; the exit status.
int run_script(const std::string& args, const fs::path& log) {
  const std::string cmd = std::string("BUILD_DIR=") + SPACEVLA_BUILD_DIR + " bash " + SPACEVLA_TRAIN_POLICY_SCRIPT +
                          " " + args + " > " + log.string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

int count_split(const json& manifest, const std::string& split) {
  int n = 0;
  for (const auto& e : manifest["episodes"]) n += e.value("split", "") == split;
  return n;
}

}  // namespace

TEST(TrainPolicyScript, CollectsJoinsTrainsAndMeasuresInOneCommand) {
  const fs::path out = fs::temp_directory_path() / ("spacevla_train_policy_" + std::to_string(::getpid()));
  const fs::path log = out.string() + ".log";
  fs::remove_all(out);
  ASSERT_EQ(run_script("--no-setup --episodes 6 --train-min 0.1 --more-min 0.1 --eval-episodes 1 --out " + out.string(), log), 0)
      << read_text(log);

  const json a = read_json(out / "data" / "a" / "dataset.json");
  const json b = read_json(out / "data" / "b" / "dataset.json");
  const json all = read_json(out / "data" / "all" / "dataset.json");
  ASSERT_EQ(a["episodes"].size(), 6u);
  ASSERT_EQ(b["episodes"].size(), 6u);
  // The second collect draws other seeds than the first: no episode twice.
  std::set<uint64_t> seeds;
  for (const auto* m : {&a, &b})
    for (const auto& e : (*m)["episodes"]) EXPECT_TRUE(seeds.insert(e["seed"].get<uint64_t>()).second) << e["seed"];
  EXPECT_EQ(a["config"]["dart_false_close"], 0.5);
  EXPECT_EQ(a["config"]["place_tolerance_m"], 0.01);
  const int train_episodes = count_split(a, "train") + count_split(b, "train");
  const int val_episodes = count_split(a, "val") + count_split(b, "val");

  const json summary = read_json(out / "summary.json");
  EXPECT_EQ(summary["train_episodes"], train_episodes);
  EXPECT_EQ(summary["val_episodes"], val_episodes);
  EXPECT_EQ(all["train_episodes"], train_episodes);
  EXPECT_DOUBLE_EQ(summary["train_budget_min"].get<double>(), 0.1);
  EXPECT_GT(summary["collect_min"].get<double>(), 0.0);
  EXPECT_GE(summary["collect_and_train_min"].get<double>(), summary["collect_min"].get<double>());

  // The train call read the union, from scratch, with the recipe's network.
  const json training = read_json(out / "train" / "training.json");
  EXPECT_EQ(fs::path(training["data"].get<std::string>()), out / "data" / "all");
  EXPECT_TRUE(training["init"].is_null() || training["init"] == "") << training["init"];
  EXPECT_EQ(summary["train_frames"], training["train_frames"]);
  EXPECT_EQ(summary["epochs"].get<std::size_t>(), training["epochs"].size());
  EXPECT_GE(training["epochs"].size(), 1u);
  EXPECT_TRUE(fs::exists(out / "train" / "last" / "weights.pt"));
  // The second call starts from the first's last checkpoint, on the same data.
  const json more = read_json(out / "train_more" / "training.json");
  EXPECT_EQ(fs::path(more["init"].get<std::string>()), out / "train" / "last");
  EXPECT_EQ(fs::path(more["data"].get<std::string>()), out / "data" / "all");
  EXPECT_DOUBLE_EQ(summary["more_budget_min"].get<double>(), 0.1);
  EXPECT_EQ(summary["more_epochs"].get<std::size_t>(), more["epochs"].size());
  EXPECT_EQ(summary["checkpoint"], (out / "train_more" / "last").string());

  // The closed loop ran the last checkpoint, and the summary carries its counts.
  const json eval = read_json(out / "eval.json");
  ASSERT_EQ(eval["episodes"].size(), 1u);
  EXPECT_EQ(eval["checkpoint"], (out / "train_more" / "last").string());
  EXPECT_EQ(summary["closed_loop"]["episodes"], 1);
  EXPECT_EQ(summary["closed_loop"]["full_task"], eval["full_success"]);
  EXPECT_EQ(summary["closed_loop"]["grasp"], eval["grasp_success"]);
  fs::remove_all(out);
  fs::remove(log);
}

TEST(TrainPolicyScript, RefusesBadOptionsNamingThemAndWritesNothing) {
  const fs::path out = fs::temp_directory_path() / ("spacevla_train_policy_bad_" + std::to_string(::getpid()));
  const fs::path log = out.string() + ".log";
  fs::remove_all(out);
  EXPECT_EQ(run_script("--no-setup --episodes 1 --out " + out.string(), log), 2);
  EXPECT_NE(read_text(log).find("--episodes"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_script("--no-setup --hours two --out " + out.string(), log), 2);
  EXPECT_NE(read_text(log).find("--hours"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_script("--no-setup --train-min 0 --out " + out.string(), log), 2);  // 0 would be no budget at all
  EXPECT_NE(read_text(log).find("--train-min"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_script("--no-setup --epochs 3 --out " + out.string(), log), 2);
  EXPECT_NE(read_text(log).find("'--epochs'"), std::string::npos) << read_text(log);
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(run_script("--help", log), 0);
  EXPECT_NE(read_text(log).find("--train-min"), std::string::npos) << read_text(log);
  fs::remove(log);
}
