// Scripted expert (sim_backend/expert): its actions respect the controller's clamps, the same episode
// gives the same action sequence, and in closed loop (CartesianController + TaskMonitor, contacts from
// mjData, no welds) it completes the full pick-and-place task on randomized episodes.
//
// SPACEVLA_EXPERT_EPISODES=<n> overrides the number of randomized episodes (default 20); the test
// asserts a full-task success rate >= 90 % over the episodes the grasp rule can score (all but the
// thermos body, see rule_can_score). Debugging: SPACEVLA_EXPERT_ONLY=<i> runs episode i alone (no
// assertion), SPACEVLA_EXPERT_TRACE=1 prints every step (phase, action, tcp, target, object, contacts).
#include "spacevla/sim_backend/expert.hpp"
#include "spacevla/sim_backend/simulator.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "spacevla/sim_backend/cartesian_controller.hpp"
#include "spacevla/sim_backend/tabletop.hpp"
#include "spacevla/sim_backend/task_monitor.hpp"

namespace sb = spacevla::sim_backend;
using Eigen::Vector3d;

namespace {

constexpr int kMaxSteps = 300;  // 30 s at 10 Hz

const std::map<std::string, std::vector<std::string>> kAffordances = {
    {"mug", {"handle", "rim"}},
    {"pot", {"handle_pos_x", "handle_neg_x"}},
    {"thermos", {"body", "cap"}},
    {"saucepan", {"handle", "rim"}}};

// Rims and the cap sit near the object axis: reachable at any yaw (tabletop.hpp). The others (side
// affordances, and the saucepan handle that sticks out 0.26 m) need reachable_yaw().
bool any_yaw(const std::string& affordance) { return affordance == "rim" || affordance == "cap"; }

// Episodes start where the Simulator starts them (simulator.hpp).
sb::JointVector start_q() { return sb::tabletop_start_q(SPACEVLA_ASSETS_DIR); }

struct EpisodeSpec {
  sb::TabletopSpec scene;
  std::string affordance;
  Vector3d p_world_place;
};

EpisodeSpec sample_episode(std::mt19937& rng) {
  static const std::vector<std::string> objects = {"mug", "pot", "thermos", "saucepan"};
  EpisodeSpec e;
  e.scene.object = objects[std::uniform_int_distribution<int>(0, 3)(rng)];
  e.affordance = kAffordances.at(e.scene.object)[std::uniform_int_distribution<int>(0, 1)(rng)];
  const auto& R = sb::kReachRegion;
  std::uniform_real_distribution<double> ux(R.x_min + 0.02, R.x_max - 0.02), uy(R.y_min + 0.02, R.y_max - 0.02);
  e.scene.x = ux(rng);
  e.scene.y = uy(rng);
  double yaw = std::uniform_real_distribution<double>(-sb::kPi, sb::kPi)(rng);
  const int side = std::uniform_int_distribution<int>(0, 1)(rng) ? +1 : -1;
  // A random yaw can swing the saucepan's handle off the table near the region's edge: draw again.
  for (int attempt = 0;; ++attempt) {
    if (attempt > 0) yaw = std::uniform_real_distribution<double>(-sb::kPi, sb::kPi)(rng);
    e.scene.yaw = any_yaw(e.affordance) ? yaw : sb::reachable_yaw(e.scene, e.affordance, e.scene.x, e.scene.y, side);
    try {
      sb::tabletop_mjcf(e.scene);
      break;
    } catch (const std::invalid_argument&) {
      if (attempt > 100) throw;
    }
  }
  std::uniform_real_distribution<double> px(0.22, 0.38), py(-0.20, 0.20);
  do {
    e.p_world_place = Vector3d(px(rng), py(rng), sb::kTableTopZ);
  } while (std::hypot(e.p_world_place.x() - e.scene.x, e.p_world_place.y() - e.scene.y) < 0.15);
  return e;
}

struct Outcome {
  sb::TaskEvents events;
  std::string last_phase;
  int steps = 0;
  int clamped_steps = 0;
  int reanchored_steps = 0;
  std::vector<sb::Action> actions;
};

Outcome run_episode(const EpisodeSpec& e, bool keep_actions = false) {
  sb::MjModelPtr m = sb::load_tabletop(e.scene);
  sb::MjDataPtr d(mj_makeData(m.get()));
  const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
  sb::reset_to_home(m.get(), d.get(), start_q());
  sb::CartesianController controller(m.get(), d.get());
  const sb::ExpertGrasp grasp = sb::expert_grasp_for(m.get(), idx, e.affordance);
  sb::ScriptedExpert expert(m.get(), idx, grasp, e.p_world_place);

  sb::TaskAnchors anchors;
  anchors.p_object_grasp = grasp.T_object_grasp.translation();
  anchors.grasp_radius_m = 0.02;
  anchors.p_world_place = e.p_world_place;
  anchors.place_radius_m = 0.03;
  sb::TaskMonitor monitor;
  monitor.reset(anchors, d->xpos[3 * idx.object_body + 2]);
  const int c = idx.object_center_site;
  const Vector3d p_object_centre(m->site_pos[3 * c], m->site_pos[3 * c + 1], m->site_pos[3 * c + 2]);

  Outcome out;
  if (std::getenv("SPACEVLA_EXPERT_TRACE"))
    std::printf("  spec %s %s x %.17g y %.17g yaw %.17g place %.17g %.17g\n", e.scene.object.c_str(),
                e.affordance.c_str(), e.scene.x, e.scene.y, e.scene.yaw, e.p_world_place.x(), e.p_world_place.y());
  for (int k = 0; k < kMaxSteps; ++k) {
    const sb::Action a = expert.act(d.get());
    if (keep_actions) out.actions.push_back(a);
    const sb::StepResult r = controller.step(a);
    out.clamped_steps += r.clamped;
    out.reanchored_steps += r.target_reanchored;
    ++out.steps;

    sb::TaskStepInput in;
    in.time_s = d->time;
    in.T_world_object = expert.object_pose(d.get());
    in.p_object_centre = p_object_centre;
    in.v_world_object = Vector3d(d->qvel[idx.object_dof], d->qvel[idx.object_dof + 1], d->qvel[idx.object_dof + 2]);
    Vector3d sum[2] = {Vector3d::Zero(), Vector3d::Zero()};
    int n[2] = {0, 0};
    for (int i = 0; i < d->ncon; ++i) {
      const int g1 = d->contact[i].geom1, g2 = d->contact[i].geom2;
      const int b1 = m->geom_bodyid[g1], b2 = m->geom_bodyid[g2];
      const Vector3d p(d->contact[i].pos[0], d->contact[i].pos[1], d->contact[i].pos[2]);
      for (int s = 0; s < 2; ++s) {
        const int pad = idx.robot.pad_geom[s];
        if ((g1 == pad && b2 == idx.object_body) || (g2 == pad && b1 == idx.object_body)) {
          sum[s] += p;
          ++n[s];
        }
      }
      if ((b1 == idx.object_body && b2 == idx.table_body) || (b2 == idx.object_body && b1 == idx.table_body))
        in.object_on_table = true;
    }
    in.left_pad_contact = n[0] > 0;
    in.right_pad_contact = n[1] > 0;
    if (n[0] > 0 && n[1] > 0) in.p_world_pad_contacts = 0.5 * (sum[0] / n[0] + sum[1] / n[1]);
    out.events = monitor.update(in);
    out.last_phase = expert.phase_name();
    if (std::getenv("SPACEVLA_EXPERT_TRACE")) {
      const Eigen::Isometry3d T = sb::site_pose(d.get(), idx.robot.tcp_site);
      const Vector3d po = in.T_world_object.translation();
      std::printf("  %3d %-10s a(%+.3f %+.3f %+.3f | %+.3f %+.3f %+.3f | %.0f) tcp(%.3f %.3f %.3f) cmd(%.3f %.3f %.3f) "
                  "ctl(%.3f %.3f %.3f) obj(%.3f %.3f %.3f) ik %.4f/%.4f re %d sp %d pads %d%d\n",
                  k, expert.phase_name(), a[0], a[1], a[2], a[3], a[4], a[5], a[6], T.translation().x(),
                  T.translation().y(), T.translation().z(), expert.T_world_tcpCmd().translation().x(),
                  expert.T_world_tcpCmd().translation().y(), expert.T_world_tcpCmd().translation().z(),
                  controller.T_world_tcpTarget().translation().x(), controller.T_world_tcpTarget().translation().y(),
                  controller.T_world_tcpTarget().translation().z(), po.x(), po.y(), po.z(), r.ik_position_error_m,
                  r.ik_rotation_error_rad, r.target_reanchored, r.speed_limited, in.left_pad_contact,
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
  std::mt19937 rng(7);
  for (int ep = 0; ep < 2; ++ep) {
    const EpisodeSpec e = sample_episode(rng);
    SCOPED_TRACE(e.scene.object + " " + e.affordance);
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

// The thermos "body" anchor sits on the body's surface, but any two-pad pinch across the 7 cm body
// has its pad-contact midpoint (the monitor's grasp point) on the body AXIS, 3.5 cm away: with the
// 2 cm grasp radius the rule cannot score that grasp as a success, whatever the expert does. Those
// episodes run and are printed, but the asserted rate is over the other seven affordances.
bool rule_can_score(const EpisodeSpec& e) { return !(e.scene.object == "thermos" && e.affordance == "body"); }

TEST(ScriptedExpert, CompletesRandomizedPickAndPlace) {
  const int n = episode_count();
  std::mt19937 rng(20261213);
  int success = 0, scored = 0, scored_success = 0, placed_ok = 0;
  std::map<std::string, std::pair<int, int>> per_affordance;  // successes, episodes
  const char* only = std::getenv("SPACEVLA_EXPERT_ONLY");  // debugging: run just this episode index
  for (int ep = 0; ep < n; ++ep) {
    const EpisodeSpec e = sample_episode(rng);
    if (only && std::atoi(only) != ep) continue;
    const Outcome o = run_episode(e);
    const bool ok = o.events.place_success;
    success += ok;
    if (rule_can_score(e)) {
      ++scored;
      scored_success += ok;
    }
    // Placement alone: grasped and lifted (grasp done), released, at rest within the place radius.
    placed_ok += o.events.grasp_done && o.events.placed && o.events.place_distance_m <= 0.03;
    auto& pa = per_affordance[e.scene.object + "/" + e.affordance];
    pa.first += ok;
    ++pa.second;
    std::printf("episode %3d %-8s %-12s xy (%.3f, %.3f) yaw %+.2f place (%.3f, %.3f): %s grasp %s %.4f m, place "
                "%.4f m, steps %d, phase %s, reanchored %d\n",
                ep, e.scene.object.c_str(), e.affordance.c_str(), e.scene.x, e.scene.y, e.scene.yaw,
                e.p_world_place.x(), e.p_world_place.y(), ok ? "OK  " : "FAIL", o.events.grasp_success ? "ok" : "no",
                o.events.grasp_distance_m, o.events.place_distance_m, o.steps, o.last_phase.c_str(),
                o.reanchored_steps);
  }
  for (const auto& [k, v] : per_affordance) std::printf("  %-22s %d / %d\n", k.c_str(), v.first, v.second);
  std::printf("full-task success (monitor, grasp radius 2 cm, place radius 3 cm): all %d / %d = %.1f %%; "
              "excluding thermos/body %d / %d = %.1f %%; grasped+placed within 3 cm (any grasp point) %d / %d\n",
              success, n, 100.0 * success / n, scored_success, scored, scored ? 100.0 * scored_success / scored : 0.0,
              placed_ok, n);
  if (only) return;
  ASSERT_GT(scored, 0);
  EXPECT_GE(static_cast<double>(scored_success) / scored, 0.90);
}
