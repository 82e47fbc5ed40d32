// The scripted expert (sim_backend/expert) through the one episode loop (loop/'s EpisodeRunner with
// an ExpertSource, unmarked): its actions respect the controller's clamps, the same episode gives the
// same action sequence, and in closed loop (CartesianController + TaskMonitor, contacts from mjData,
// no welds) it completes the full pick-and-place task on randomized episodes.
//
// SPACEVLA_EXPERT_EPISODES=<n> overrides the number of randomized episodes (default 20); the test
// asserts a full-task success rate >= 90 %. SPACEVLA_EXPERT_FIRST_SEED (default 1000) and
// SPACEVLA_EXPERT_STEP (max_step_m, default 0.04; collect uses 0.007) pick other episodes and speeds. Debugging: SPACEVLA_EXPERT_ONLY=<i> runs episode i alone (no
// assertion), SPACEVLA_EXPERT_TRACE=1 prints every step (phase, action, tcp, target, object, contacts).
#include "spacevla/loop/episode_runner.hpp"
#include "spacevla/sim_backend/expert.hpp"
#include "spacevla/sim_backend/simulator.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "spacevla/sim_backend/cartesian_controller.hpp"
#include "spacevla/sim_backend/tabletop.hpp"
#include "spacevla/sim_backend/task_input.hpp"
#include "spacevla/sim_backend/task_monitor.hpp"

namespace sb = spacevla::sim_backend;
namespace loop = spacevla::loop;
using Eigen::Vector3d;

namespace {

constexpr int kMaxSteps = 300;  // 30 s at 10 Hz


// The Simulator's episodes (plan_episode) through the one episode loop (episode_runner.hpp) that
// collect and the demo use, rendering 16x16 (the smallest frame: the test needs none).
struct Outcome {
  sb::EpisodeInfo episode;
  loop::EpisodeOutcome result;
  std::vector<sb::Action> actions;
};

sb::Simulator& simulator() {
  static sb::Simulator sim = [] {
    sb::SimOptions options;
    options.assets_dir = SPACEVLA_ASSETS_DIR;
    return sb::Simulator(options);
  }();
  return sim;
}

loop::EpisodeOutcome run_expert(sb::Simulator& sim, const sb::EpisodeConfig& config, const sb::ExpertConfig& expert,
                                const std::function<void(const loop::StepRecord&)>& on_step) {
  loop::ExpertSource source(expert);
  loop::RunOptions run;
  run.max_steps = kMaxSteps;
  return loop::EpisodeRunner(sim, nullptr).run(config, source, run, on_step);
}

Outcome run_episode(uint64_t seed, bool keep_actions = false) {
  sb::Simulator& sim = simulator();
  sb::EpisodeConfig config;
  config.seed = seed;
  config.width = config.height = 16;
  const bool trace = std::getenv("SPACEVLA_EXPERT_TRACE") != nullptr;
  Outcome out;
  sb::ExpertConfig expert;
  if (const char* step = std::getenv("SPACEVLA_EXPERT_STEP")) expert.max_step_m = std::atof(step);  // e.g. collect's 0.007
  out.result = run_expert(sim, config, expert, [&](const loop::StepRecord& s) {
    if (keep_actions && s.has_action) out.actions.push_back(s.executed);
    if (!trace) return;
    const mjModel* m = sim.model();
    const mjData* d = sim.data();
    const sb::TabletopIndices& idx = sim.indices();
    if (s.obs.step_index == 0) {
      const sb::EpisodeInfo& e = sim.episode();
      std::printf("  spec %s %s x %.17g y %.17g yaw %.17g place %.17g %.17g\n", e.object.c_str(), e.affordance.c_str(),
                  e.spec.x, e.spec.y, e.spec.yaw, e.anchors.p_world_place.x(), e.anchors.p_world_place.y());
    }
    const sb::TaskStepInput in = sb::task_step_input(m, d, idx);
    const Vector3d t = s.obs.T_world_tcp.translation(), po = s.obs.T_world_object.translation();
    const Vector3d ctl = sim.controller().T_world_tcpTarget().translation();
    const sb::StepResult& r = sim.last_step();
    const sb::Action& a = s.executed;
    std::printf("  %3d %-10s a(%+.3f %+.3f %+.3f | %+.3f %+.3f %+.3f | %.0f) tcp(%.3f %.3f %.3f) ctl(%.3f %.3f %.3f) "
                "obj(%.3f %.3f %.3f) tilt %.1f ik %.4f/%.4f re %d sp %d pads %d%d\n",
                s.obs.step_index, s.actor_phase, a[0], a[1], a[2], a[3], a[4], a[5], a[6], t.x(), t.y(), t.z(), ctl.x(),
                ctl.y(), ctl.z(), po.x(), po.y(), po.z(),
                std::acos(std::clamp(s.obs.T_world_object.linear()(2, 2), -1.0, 1.0)) * 180 / M_PI,
                r.ik_position_error_m, r.ik_rotation_error_rad, r.target_reanchored, r.speed_limited, in.left_pad_contact,
                in.right_pad_contact);
    for (int i = 0; i < d->ncon; ++i) {
      const int g1 = d->contact[i].geom1, g2 = d->contact[i].geom2;
      const int b1 = m->geom_bodyid[g1], b2 = m->geom_bodyid[g2];
      const bool robot1 = b1 != 0 && b1 != idx.table_body && b1 != idx.object_body;
      const bool robot2 = b2 != 0 && b2 != idx.table_body && b2 != idx.object_body;
      if (robot1 != robot2) {
        const char* n1 = mj_id2name(m, mjOBJ_GEOM, g1);
        const char* n2 = mj_id2name(m, mjOBJ_GEOM, g2);
        std::printf("      contact %s / %s\n", n1 ? n1 : "?", n2 ? n2 : "?");
      }
    }
  });
  out.episode = sim.episode();
  return out;
}

// p in [0, 1] of a copy, nearest rank (enough for a test's figures).
double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(std::ceil(p * (v.size() - 1))))];
}

// Every step's label-vs-motion errors over several episodes, and the worst episode drift.
struct LabelMotionFigures {
  std::vector<double> translation_m, rotation_rad;
  double max_drift_m = 0;
  void add(const loop::LabelMotionTracker& t) {
    translation_m.insert(translation_m.end(), t.translation_errors_m().begin(), t.translation_errors_m().end());
    rotation_rad.insert(rotation_rad.end(), t.rotation_errors_rad().begin(), t.rotation_errors_rad().end());
    max_drift_m = std::max(max_drift_m, t.max_drift_m());
  }
  void print() const {
    std::printf("label vs motion over %zu steps: translation p50 %.3f p99 %.3f max %.3f mm, rotation p99 %.5f max "
                "%.5f rad, max episode drift %.2f mm\n",
                translation_m.size(), 1e3 * percentile(translation_m, 0.5), 1e3 * percentile(translation_m, 0.99),
                1e3 * percentile(translation_m, 1.0), percentile(rotation_rad, 0.99), percentile(rotation_rad, 1.0),
                1e3 * max_drift_m);
  }
};

int episode_count() {
  const char* env = std::getenv("SPACEVLA_EXPERT_EPISODES");
  if (env && std::atoi(env) > 0) return std::atoi(env);
  return 20;
}

}  // namespace

TEST(ScriptedExpert, ActionsRespectTheClampsAndAreDeterministic) {
  for (uint64_t seed : {7u, 8u}) {
    const Outcome a = run_episode(seed, true), b = run_episode(seed, true);
    SCOPED_TRACE(a.episode.object + " " + a.episode.affordance);
    ASSERT_EQ(a.actions.size(), b.actions.size());
    for (size_t k = 0; k < a.actions.size(); ++k) {
      for (int i = 0; i < 7; ++i) ASSERT_EQ(a.actions[k][i], b.actions[k][i]) << "step " << k << " component " << i;
      for (int i = 0; i < 3; ++i) EXPECT_LE(std::abs(a.actions[k][i]), 0.04 + 1e-12) << "step " << k;
      for (int i = 3; i < 6; ++i) EXPECT_LE(std::abs(a.actions[k][i]), 0.2) << "step " << k;
      EXPECT_TRUE(a.actions[k][6] == 0.0 || a.actions[k][6] == 1.0);
    }
    EXPECT_EQ(a.result.clamped_steps, 0);
  }
}

// Episodes are the Simulator's (seeds kFirstSeed, kFirstSeed + 1, ...), scored by the TaskMonitor's
// rules with the grasp point where the gripper's centre line enters the object (task_input.hpp).
constexpr uint64_t kFirstSeed = 1000;

TEST(ScriptedExpert, CompletesRandomizedPickAndPlace) {
  const int n = episode_count();
  int success = 0, placed_ok = 0, disturbed = 0;
  LabelMotionFigures labels;
  std::map<std::string, std::pair<int, int>> per_affordance;  // successes, episodes
  const char* only = std::getenv("SPACEVLA_EXPERT_ONLY");  // debugging: run just this episode index
  for (int ep = 0; ep < n; ++ep) {
    if (only && std::atoi(only) != ep) continue;
    const char* first = std::getenv("SPACEVLA_EXPERT_FIRST_SEED");
    const Outcome o = run_episode((first ? std::strtoull(first, nullptr, 10) : kFirstSeed) + ep);
    const sb::EpisodeInfo& e = o.episode;
    const sb::TaskEvents& ev = o.result.events;
    // Success as collect counts it: the task rules' full task, and the object not pushed before
    // the grasp.
    EXPECT_FALSE(o.result.failed()) << loop::to_string(o.result.reason) << ": " << o.result.message;
    const bool ok = o.result.clean_success();
    disturbed += o.result.disturbed_before_grasp;
    labels.add(o.result.label_motion);
    success += ok;
    // Placement alone: grasped and lifted (grasp done), released, at rest within the place radius.
    placed_ok += ev.grasp_done && ev.placed && ev.place_distance_m <= 0.03;
    auto& pa = per_affordance[e.object + "/" + e.affordance];
    pa.first += ok;
    ++pa.second;
    std::printf("episode %3d %-8s %-12s xy (%.3f, %.3f) yaw %+.2f place (%.3f, %.3f): %s grasp %s %.4f m, place "
                "%.4f m, steps %d, phase %s, reanchored %d%s\n",
                ep, e.object.c_str(), e.affordance.c_str(), e.spec.x, e.spec.y, e.spec.yaw, e.anchors.p_world_place.x(),
                e.anchors.p_world_place.y(), ok ? "OK  " : "FAIL", ev.grasp_success ? "ok" : "no", ev.grasp_distance_m,
                ev.place_distance_m, o.result.steps, o.result.last_phase.c_str(), o.result.reanchored_steps,
                o.result.disturbed_before_grasp ? ", DISTURBED before the grasp" : "");
  }
  for (const auto& [k, v] : per_affordance) std::printf("  %-22s %d / %d\n", k.c_str(), v.first, v.second);
  std::printf("full-task success (monitor, grasp radius 2 cm, place radius 3 cm): %d / %d = %.1f %%; "
              "grasped+placed within 3 cm (any grasp point) %d / %d; object disturbed before the grasp %d\n",
              success, n, 100.0 * success / n, placed_ok, n, disturbed);
  labels.print();
  if (only) return;
  EXPECT_GE(static_cast<double>(success) / n, 0.90);
}

// The recorded action is the motion (issue 7 section 3): every action the expert returns is executed
// by the controller within its control step, so the tcp's measured motion t -> t+1 matches it. Over a
// handful of episodes (both expert speeds: the default and collect's 7 mm step; side and top-down
// grasps): per-step translation error p99 <= 1 mm, rotation p99 <= 0.01 rad, the labels summed over an
// episode within 1 cm of the executed path, and no step clamped, speed-limited or re-anchored.
TEST(ScriptedExpert, RecordedActionsAreTheExecutedMotion) {
  LabelMotionFigures labels;
  for (double step_m : {0.04, 0.007}) {
    for (uint64_t seed : {3u, 1001u, 1003u}) {
      sb::Simulator& sim = simulator();
      sb::EpisodeConfig config;
      config.seed = seed;
      config.width = config.height = 16;
      sb::ExpertConfig expert;
      expert.max_step_m = step_m;
      std::vector<std::string> phases;
      const loop::EpisodeOutcome r = run_expert(sim, config, expert, [&](const loop::StepRecord& s) {
        phases.push_back(s.actor_phase);
      });
      if (std::getenv("LABEL_TRACE"))
        for (size_t k = 0; k < r.label_motion.translation_errors_m().size(); ++k)
          if (r.label_motion.translation_errors_m()[k] > 5e-4 || r.label_motion.rotation_errors_rad()[k] > 5e-3)
            std::printf("step %3zu %-10s %.2f mm %.4f rad\n", k, phases[k].c_str(), 1e3 * r.label_motion.translation_errors_m()[k], r.label_motion.rotation_errors_rad()[k]);
      SCOPED_TRACE(sim.episode().object + " " + sim.episode().affordance + " seed " + std::to_string(seed));
      EXPECT_EQ(r.clamped_steps, 0);
      EXPECT_EQ(r.speed_limited_steps, 0);
      EXPECT_EQ(r.reanchored_steps, 0);
      EXPECT_EQ(static_cast<int>(r.label_motion.translation_errors_m().size()), r.steps);
      EXPECT_LE(r.label_motion.max_drift_m(), 0.01);
      labels.add(r.label_motion);
    }
  }
  labels.print();
  EXPECT_LE(percentile(labels.translation_m, 0.99), 1e-3);
  EXPECT_LE(percentile(labels.rotation_rad, 0.99), 0.01);
  EXPECT_LE(labels.max_drift_m, 0.01);
}

// ExpertConfig::side_pitch_rad: a side handle is grasped with the tool pitched that far below
// horizontal, the thermos body (ExpertGrasp::pitch_side_approach false) with it horizontal, and 0
// keeps the handle horizontal too. Read where the gripper first closes: the measured tool z's
// vertical component is -sin(pitch). A pitch at which the tool would stop being a side grasp is
// refused.
TEST(ScriptedExpert, SideHandlesComeInPitchedAndTheBodyHorizontal) {
  sb::Simulator& sim = simulator();
  auto first_seed_with = [&](const std::string& object, const std::string& affordance) {
    for (uint64_t seed = kFirstSeed; seed < kFirstSeed + 200; ++seed) {
      sb::EpisodeConfig config;
      config.seed = seed;
      config.width = config.height = 16;
      sim.reset(config);
      if (sim.episode().object == object && sim.episode().affordance == affordance) return seed;
    }
    ADD_FAILURE() << "no " << object << "/" << affordance << " among the seeds";
    return kFirstSeed;
  };
  // The tool z's world z where the executed gripper command first closes (NaN if it never does).
  auto tool_z_at_close = [&](uint64_t seed, double pitch_rad) {
    sb::EpisodeConfig config;
    config.seed = seed;
    config.width = config.height = 16;
    sb::ExpertConfig expert;
    expert.side_pitch_rad = pitch_rad;
    double z = std::nan("");
    run_expert(sim, config, expert, [&](const loop::StepRecord& s) {
      if (s.has_action && s.executed[6] == 0.0 && std::isnan(z)) z = s.obs.T_world_tcp.linear()(2, 2);
    });
    return z;
  };
  const double pitch = 40 * M_PI / 180;
  const uint64_t pot = first_seed_with("pot", "handle_pos_x"), mug = first_seed_with("mug", "handle"),
                 body = first_seed_with("thermos", "body");
  for (uint64_t seed : {pot, mug}) {
    EXPECT_NEAR(tool_z_at_close(seed, pitch), -std::sin(pitch), 0.05) << "handle, seed " << seed;
    EXPECT_NEAR(tool_z_at_close(seed, 0.0), 0.0, 0.05) << "handle unpitched, seed " << seed;
  }
  EXPECT_NEAR(tool_z_at_close(body, pitch), 0.0, 0.05) << "thermos body, seed " << body;

  sb::TabletopSpec spec;
  spec.object = "mug";
  sb::MjModelPtr m = sb::load_tabletop(spec);
  const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
  const sb::ExpertGrasp handle = sb::expert_grasp_for(m.get(), idx, "handle");
  EXPECT_TRUE(handle.pitch_side_approach);
  EXPECT_FALSE(sb::expert_grasp_for(m.get(), idx, "rim").pitch_side_approach);
  sb::ExpertConfig too_steep;
  too_steep.side_pitch_rad = 0.8;  // past asin(0.7): the tool would read as top-down
  EXPECT_THROW(sb::ScriptedExpert(m.get(), idx, handle, Vector3d(0.3, 0, 0.05), too_steep), std::invalid_argument);
}
