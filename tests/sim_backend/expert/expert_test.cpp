// Scripted expert (sim_backend/expert): its actions respect the controller's clamps, the same episode
// gives the same action sequence, and in closed loop (CartesianController + TaskMonitor, contacts from
// mjData, no welds) it completes the full pick-and-place task on randomized episodes.
//
// SPACEVLA_EXPERT_EPISODES=<n> overrides the number of randomized episodes (default 20); the test
// asserts a full-task success rate >= 90 %. Debugging: SPACEVLA_EXPERT_ONLY=<i> runs episode i alone (no
// assertion), SPACEVLA_EXPERT_TRACE=1 prints every step (phase, action, tcp, target, object, contacts).
#include "spacevla/sim_backend/expert.hpp"
#include "spacevla/sim_backend/simulator.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "spacevla/sim_backend/cartesian_controller.hpp"
#include "spacevla/sim_backend/tabletop.hpp"
#include "spacevla/sim_backend/task_input.hpp"
#include "spacevla/sim_backend/task_monitor.hpp"

namespace sb = spacevla::sim_backend;
using Eigen::Vector3d;

namespace {

constexpr int kMaxSteps = 300;  // 30 s at 10 Hz


// Episodes start where the Simulator starts them (simulator.hpp).
sb::JointVector start_q() { return sb::tabletop_start_q(SPACEVLA_ASSETS_DIR); }

// The Simulator's episode distribution (plan_episode), without its renderer.
sb::EpisodeInfo sample_episode(uint64_t seed) {
  sb::EpisodeConfig config;
  config.seed = seed;
  sb::SimOptions options;
  options.assets_dir = SPACEVLA_ASSETS_DIR;
  return sb::plan_episode(config, options);
}

struct Outcome {
  sb::TaskEvents events;
  std::string last_phase;
  int steps = 0;
  int clamped_steps = 0;
  int reanchored_steps = 0;
  std::vector<sb::Action> actions;
};

Outcome run_episode(const sb::EpisodeInfo& e, bool keep_actions = false) {
  sb::MjModelPtr m = sb::load_tabletop(e.spec);
  sb::MjDataPtr d(mj_makeData(m.get()));
  const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
  sb::reset_to_home(m.get(), d.get(), start_q());
  sb::CartesianController controller(m.get(), d.get());
  const sb::ExpertGrasp grasp = sb::expert_grasp_for(m.get(), idx, e.affordance);
  sb::ScriptedExpert expert(m.get(), idx, grasp, e.anchors.p_world_place);

  sb::TaskMonitor monitor;
  monitor.reset(e.anchors, d->xpos[3 * idx.object_body + 2]);

  Outcome out;
  if (std::getenv("SPACEVLA_EXPERT_TRACE"))
    std::printf("  spec %s %s x %.17g y %.17g yaw %.17g place %.17g %.17g\n", e.object.c_str(), e.affordance.c_str(),
                e.spec.x, e.spec.y, e.spec.yaw, e.anchors.p_world_place.x(), e.anchors.p_world_place.y());
  for (int k = 0; k < kMaxSteps; ++k) {
    const sb::Action a = expert.act(d.get());
    if (keep_actions) out.actions.push_back(a);
    const sb::StepResult r = controller.step(a);
    out.clamped_steps += r.clamped;
    out.reanchored_steps += r.target_reanchored;
    ++out.steps;

    const sb::TaskStepInput in = sb::task_step_input(m.get(), d.get(), idx);
    out.events = monitor.update(in);
    out.last_phase = expert.phase_name();
    if (std::getenv("SPACEVLA_EXPERT_TRACE")) {
      const Eigen::Isometry3d T = sb::site_pose(d.get(), idx.robot.tcp_site);
      const Vector3d po = in.T_world_object.translation();
      std::printf("  %3d %-10s a(%+.3f %+.3f %+.3f | %+.3f %+.3f %+.3f | %.0f) tcp(%.3f %.3f %.3f) cmd(%.3f %.3f %.3f) "
                  "ctl(%.3f %.3f %.3f) obj(%.3f %.3f %.3f) tilt %.1f ik %.4f/%.4f re %d sp %d pads %d%d\n",
                  k, expert.phase_name(), a[0], a[1], a[2], a[3], a[4], a[5], a[6], T.translation().x(),
                  T.translation().y(), T.translation().z(), expert.T_world_tcpCmd().translation().x(),
                  expert.T_world_tcpCmd().translation().y(), expert.T_world_tcpCmd().translation().z(),
                  controller.T_world_tcpTarget().translation().x(), controller.T_world_tcpTarget().translation().y(),
                  controller.T_world_tcpTarget().translation().z(), po.x(), po.y(), po.z(),
                  std::acos(std::clamp(in.T_world_object.linear()(2, 2), -1.0, 1.0)) * 180 / M_PI,
                  r.ik_position_error_m, r.ik_rotation_error_rad, r.target_reanchored, r.speed_limited, in.left_pad_contact,
                  in.right_pad_contact);
      for (int i = 0; i < d->ncon; ++i) {
        const int g1 = d->contact[i].geom1, g2 = d->contact[i].geom2;
        const int b1 = m->geom_bodyid[g1], b2 = m->geom_bodyid[g2];
        const bool robot1 = b1 != 0 && b1 != idx.table_body && b1 != idx.object_body;
        const bool robot2 = b2 != 0 && b2 != idx.table_body && b2 != idx.object_body;
        if (robot1 != robot2) {
          const char* n1 = mj_id2name(m.get(), mjOBJ_GEOM, g1);
          const char* n2 = mj_id2name(m.get(), mjOBJ_GEOM, g2);
          std::printf("      contact %s / %s\n", n1 ? n1 : "?", n2 ? n2 : "?");
        }
      }
    }
    if (out.events.done) break;
  }
  return out;
}

int episode_count() {
  const char* env = std::getenv("SPACEVLA_EXPERT_EPISODES");
  if (env && std::atoi(env) > 0) return std::atoi(env);
  return 20;
}

}  // namespace

TEST(ScriptedExpert, GraspForUnknownAffordanceFails) {
  sb::TabletopSpec s;
  s.object = "mug";
  sb::MjModelPtr m = sb::load_tabletop(s);
  const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
  EXPECT_THROW(sb::expert_grasp_for(m.get(), idx, "spout"), std::invalid_argument);
  const sb::ExpertGrasp rim = sb::expert_grasp_for(m.get(), idx, "rim");
  EXPECT_NEAR(std::abs(rim.closing_axis_object.x()), 1.0, 1e-9);  // across the wall (radial)
  const sb::ExpertGrasp handle = sb::expert_grasp_for(m.get(), idx, "handle");
  EXPECT_NEAR(std::abs(handle.closing_axis_object.y()), 1.0, 1e-9);  // across the vertical tube
}

TEST(ScriptedExpert, ActionsRespectTheClampsAndAreDeterministic) {
  for (uint64_t seed : {7u, 8u}) {
    const sb::EpisodeInfo e = sample_episode(seed);
    SCOPED_TRACE(e.object + " " + e.affordance);
    const Outcome a = run_episode(e, true), b = run_episode(e, true);
    ASSERT_EQ(a.actions.size(), b.actions.size());
    for (size_t k = 0; k < a.actions.size(); ++k) {
      for (int i = 0; i < 7; ++i) ASSERT_EQ(a.actions[k][i], b.actions[k][i]) << "step " << k << " component " << i;
      for (int i = 0; i < 3; ++i) EXPECT_LE(std::abs(a.actions[k][i]), 0.04 + 1e-12) << "step " << k;
      for (int i = 3; i < 6; ++i) EXPECT_LE(std::abs(a.actions[k][i]), 0.2) << "step " << k;
      EXPECT_TRUE(a.actions[k][6] == 0.0 || a.actions[k][6] == 1.0);
    }
    EXPECT_EQ(a.clamped_steps, 0);
  }
}

// Episodes are the Simulator's (seeds kFirstSeed, kFirstSeed + 1, ...), scored by the TaskMonitor's
// rules with the grasp point where the gripper's centre line enters the object (task_input.hpp).
constexpr uint64_t kFirstSeed = 1000;

TEST(ScriptedExpert, CompletesRandomizedPickAndPlace) {
  const int n = episode_count();
  int success = 0, placed_ok = 0;
  std::map<std::string, std::pair<int, int>> per_affordance;  // successes, episodes
  const char* only = std::getenv("SPACEVLA_EXPERT_ONLY");  // debugging: run just this episode index
  for (int ep = 0; ep < n; ++ep) {
    if (only && std::atoi(only) != ep) continue;
    const sb::EpisodeInfo e = sample_episode(kFirstSeed + ep);
    const Outcome o = run_episode(e);
    const bool ok = o.events.place_success;
    success += ok;
    // Placement alone: grasped and lifted (grasp done), released, at rest within the place radius.
    placed_ok += o.events.grasp_done && o.events.placed && o.events.place_distance_m <= 0.03;
    auto& pa = per_affordance[e.object + "/" + e.affordance];
    pa.first += ok;
    ++pa.second;
    std::printf("episode %3d %-8s %-12s xy (%.3f, %.3f) yaw %+.2f place (%.3f, %.3f): %s grasp %s %.4f m, place "
                "%.4f m, steps %d, phase %s, reanchored %d\n",
                ep, e.object.c_str(), e.affordance.c_str(), e.spec.x, e.spec.y, e.spec.yaw, e.anchors.p_world_place.x(),
                e.anchors.p_world_place.y(), ok ? "OK  " : "FAIL", o.events.grasp_success ? "ok" : "no",
                o.events.grasp_distance_m, o.events.place_distance_m, o.steps, o.last_phase.c_str(), o.reanchored_steps);
  }
  for (const auto& [k, v] : per_affordance) std::printf("  %-22s %d / %d\n", k.c_str(), v.first, v.second);
  std::printf("full-task success (monitor, grasp radius 2 cm, place radius 3 cm): %d / %d = %.1f %%; "
              "grasped+placed within 3 cm (any grasp point) %d / %d\n",
              success, n, 100.0 * success / n, placed_ok, n);
  if (only) return;
  EXPECT_GE(static_cast<double>(success) / n, 0.90);
}
