// The shipped tinyvla checkpoints (assets/policies/, produced by the commands in their README):
//   * they load and declare the statistics keys collect writes;
//   * offline: on expert episodes of held-out seeds (the val split's kind, recorded live through the
//     episode runner), the next-step translation error of chunk[0] stays within the figure measured
//     when they were trained (training.json beside them), with margin;
//   * closed loop: a few static-camera episodes run to their end with valid actions, and the median
//     of the gripper's closest approach to the grasp anchor stays below a bound that the shipped
//     policy's own spread (40 fresh episodes) exceeds in fewer than 1 in 1000 draws, and that the
//     no-anchor baseline (median ~16 cm) never meets. Whatever the success count, this guards the
//     weights against regressions in the sim, the marks or the action convention: any of those moves
//     the arm elsewhere.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "closed_loop.hpp"
#include "spacevla/anchor_server/engine.hpp"
#include "spacevla/loop/action_source.hpp"
#include "spacevla/loop/anchor_client.hpp"
#include "spacevla/loop/episode_runner.hpp"
#include "spacevla/tinyvla/tinyvla_policy.hpp"

namespace fs = std::filesystem;
namespace ex = spacevla::experiments;
using namespace spacevla;

namespace {
const fs::path kPolicies = fs::path(SPACEVLA_ASSETS_DIR) / "policies";

nlohmann::json shipped_record(const std::string& name) {
  std::ifstream in(kPolicies / name / "shipped.json");
  return nlohmann::json::parse(in);
}

// Mean next-step translation error (cm) of the policy's chunk[0] on the expert's own states.
struct OfflineError {
  double policy_cm = 0;      // mean 100 |dp_policy - dp_expert|
  double standstill_cm = 0;  // the same for a policy that never moves: mean 100 |dp_expert|
};

OfflineError offline_error_cm(const std::string& name, bool anchors, const std::vector<uint64_t>& seeds) {
  tinyvla::TinyVlaPolicyOptions po;
  po.temporal_ensemble = false;
  tinyvla::TinyVlaPolicy policy((kPolicies / name).string(), po);
  sim_backend::SimOptions so;
  so.assets_dir = SPACEVLA_ASSETS_DIR;
  sim_backend::Simulator sim(so);
  const fs::path db = fs::temp_directory_path() / ("shipped_policy_test_" + std::to_string(::getpid()) + ".db");
  anchor_server::EngineOptions eo;
  eo.db_path = db.string();
  eo.assets_dir = SPACEVLA_ASSETS_DIR;
  anchor_server::AnchorEngine engine(eo);
  loop::AnchorClient client(engine);
  loop::AnchorMarker marker(client, "shipped_policy_test");
  loop::EpisodeRunner runner(sim, anchors ? &marker : nullptr);
  sim_backend::ExpertConfig expert_config;
  expert_config.max_step_m = 0.007;  // collect's default
  // The shipped weights were trained on horizontal side grasps (the expert before side_pitch_rad):
  // their labels are what this error is measured against.
  expert_config.side_pitch_rad = 0;
  double sum = 0, still = 0;
  int n = 0;
  for (uint64_t seed : seeds) {
    loop::ExpertSource expert(expert_config);
    loop::RunOptions ro;
    sim_backend::EpisodeConfig config;
    config.seed = seed;
    runner.run(config, expert, ro, [&](const loop::StepRecord& r) {
      if (!r.has_action || r.step_index % 5 != 0) return;
      policy::PolicyInput in;
      in.rgb_marked = r.marked;
      in.instruction = anchors ? loop::kAnchorInstruction : loop::kNoAnchorInstruction;
      in.robot = policy::RobotState{r.obs.T_world_tcp, r.obs.gripper_opening, {}};
      in.stage = r.stage;
      if (policy.wants_depth()) in.depth_m = r.obs.frame.depth_m;  // rendered: the marker asks for it
      const auto out = policy.predict(in);
      double e2 = 0, s2 = 0;
      for (int d = 0; d < 3; ++d) {
        e2 += std::pow(out.action[d] - r.label[d], 2);
        s2 += std::pow(r.label[d], 2);
      }
      sum += 100 * std::sqrt(e2);
      still += 100 * std::sqrt(s2);
      ++n;
    });
  }
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db.string() + suffix);
  return {n ? sum / n : 1e9, n ? still / n : 0};
}

}  // namespace

TEST(ShippedPolicy, CheckpointsLoadWithTheirKeys) {
  tinyvla::TinyVlaPolicy anchors((kPolicies / "tinyvla_anchors").string());
  EXPECT_EQ(anchors.unnorm_keys(), std::vector<std::string>{"spacevla_tabletop"});
  EXPECT_NE(anchors.checkpoint().instruction.find("green"), std::string::npos);
  tinyvla::TinyVlaPolicy none((kPolicies / "tinyvla_no_anchors").string());
  EXPECT_EQ(none.unnorm_keys(), std::vector<std::string>{"spacevla_tabletop_no_anchors"});
}

TEST(ShippedPolicy, OfflineErrorOnHeldOutExpertStates) {
  const nlohmann::json shipped = shipped_record("tinyvla_anchors");
  const double shipped_cm = shipped.at("offline_next_step_error_cm").get<double>();
  const OfflineError e = offline_error_cm("tinyvla_anchors", true, {1, 3});
  std::printf("offline next-step error %.3f cm (shipped %.3f cm; standing still %.3f cm)\n", e.policy_cm, shipped_cm,
              e.standstill_cm);
  EXPECT_LT(e.policy_cm, shipped_cm * 1.25 + 0.02);
  EXPECT_LT(e.policy_cm, e.standstill_cm);  // it predicts motion, not just "hold still"
}

TEST(ShippedPolicy, ClosedLoopGetsAsCloseToTheGraspAnchorAsShipped) {
  const nlohmann::json shipped = shipped_record("tinyvla_anchors");
  ex::ClosedLoopOptions c;
  c.seeds = shipped.at("closed_loop_seeds").get<std::vector<uint64_t>>();
  c.assets_dir = SPACEVLA_ASSETS_DIR;
  c.max_steps = shipped.at("closed_loop_max_steps").get<int>();
  c.workers = 1;
  const auto s = ex::run_closed_loop([] {
    return std::make_unique<tinyvla::TinyVlaPolicy>((kPolicies / "tinyvla_anchors").string());
  }, c);
  std::vector<double> closest_m;
  for (const auto& e : s.episodes) {
    EXPECT_TRUE(e.end_reason == "task_done" || e.end_reason == "step_limit" || e.end_reason == "time_limit") << e.seed << ": " << e.message;
    EXPECT_GE(e.closest_to_grasp_m, 0) << e.seed;
    closest_m.push_back(e.closest_to_grasp_m);
  }
  ASSERT_EQ(closest_m.size(), 4u);
  std::sort(closest_m.begin(), closest_m.end());
  const double median_closest_m = 0.5 * (closest_m[1] + closest_m[2]);
  std::printf("closed loop: full task %d/%zu, median closest approach to the grasp anchor %.1f cm\n", s.full_successes(),
              s.episodes.size(), 100 * median_closest_m);
  EXPECT_GE(s.full_successes(), shipped.at("closed_loop_full_success").get<int>());
  EXPECT_LT(median_closest_m, shipped.at("closed_loop_median_closest_max_m").get<double>());
}
