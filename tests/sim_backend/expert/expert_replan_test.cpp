// The scripted expert acting from ANY state it is handed (ExpertConfig::plan_from_measured): what
// DAgger relabelling and DART noise injection need (issue 8 section 3). Real MuJoCo episodes of the
// Simulator's distribution (plan_episode, seeds kFirstSeed + i), judged by the Simulator's task
// monitor (place success: the full task, grasp within the grasp anchor, object at rest within the
// place anchor), each through a tiny local loop here: observe -> expert.act(mjData) -> what is
// executed -> Simulator::step.
//
//   DART        execute the expert's action + N(0, sigma) (3 mm per translation component, 0.02 rad per
//               rotation component, clipped to the controller's limits, gripper untouched);
//   hand-over   another actor (a seeded noisy walk, ~1 cm per step, towards a point near the object,
//               sometimes closing the gripper) drives for 15-30 steps, then a fresh expert takes over;
//   relabel     (DAgger's shape) every step the expert labels the state; half the steps execute the
//               label, the others the label + large noise (1 cm, 0.05 rad per component);
//   drop        during the carry the gripper is forced open for 4 steps (the object falls); the expert
//               keeps labelling and then drives again: it must grasp the object again and place it
//               (judged by a task monitor started after the drop, since the Simulator's counts the
//               drop as the end of the episode).
//
// ExpertReplan.* run a few seeds (the default run, label integration); ExpertReplanSlow.* the ~30
// seed figures, default mode (plan_from_measured off, for comparison) and the new mode (label slow).
// SPACEVLA_REPLAN_EPISODES=<n> overrides the slow tests' episode count.
#include "spacevla/sim_backend/expert.hpp"
#include "spacevla/sim_backend/simulator.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "spacevla/sim_backend/cartesian_controller.hpp"
#include "spacevla/sim_backend/tabletop.hpp"
#include "spacevla/sim_backend/task_input.hpp"
#include "spacevla/sim_backend/task_monitor.hpp"

namespace sb = spacevla::sim_backend;
using Eigen::Vector3d;

namespace {

constexpr int kMaxSteps = 300;  // the task rules' 30 s at 10 Hz
constexpr uint64_t kFirstSeed = 1000;

sb::Simulator& simulator() {
  static sb::Simulator sim = [] {
    sb::SimOptions options;
    options.assets_dir = SPACEVLA_ASSETS_DIR;
    return sb::Simulator(options);
  }();
  return sim;
}

// The Simulator reset to a seed's episode at a 16x16 render (these tests read no pixels).
const sb::SimObservation& reset_small(uint64_t seed) {
  sb::EpisodeConfig config;
  config.seed = seed;
  config.width = config.height = 16;
  return simulator().reset(config);
}

// The first n seeds from kFirstSeed (of the next 12) whose grasp is top-down.
std::vector<uint64_t> top_down_seeds(size_t n) {
  sb::Simulator& sim = simulator();
  std::vector<uint64_t> seeds;
  for (uint64_t seed = kFirstSeed; seed < kFirstSeed + 12 && seeds.size() < n; ++seed) {
    const sb::SimObservation& obs = reset_small(seed);
    const sb::ExpertGrasp grasp = sb::expert_grasp_for(sim.model(), sim.indices(), sim.episode().affordance);
    if ((obs.T_world_object * grasp.T_object_grasp).linear()(2, 2) >= 0.9) seeds.push_back(seed);
  }
  return seeds;
}

// SPACEVLA_REPLAN_ONLY=<seed>: that seed alone (debugging).
bool skip_seed(uint64_t seed) {
  const char* only = std::getenv("SPACEVLA_REPLAN_ONLY");
  return only && std::strtoull(only, nullptr, 10) != seed;
}

int slow_episode_count() {
  const char* env = std::getenv("SPACEVLA_REPLAN_EPISODES");
  return env && std::atoi(env) > 0 ? std::atoi(env) : 30;
}

sb::ExpertConfig expert_config(bool plan_from_measured, bool funnel = false) {
  sb::ExpertConfig c;
  c.plan_from_measured = plan_from_measured;
  c.funnel = funnel;
  return c;
}

// An action with every pose component clipped to the controller's per-step limits.
sb::Action clipped(sb::Action a, const sb::CartesianControllerConfig& limits) {
  for (int i = 0; i < 3; ++i) a[i] = std::clamp(a[i], -limits.max_translation_m, limits.max_translation_m);
  for (int i = 3; i < 6; ++i) a[i] = std::clamp(a[i], -limits.max_rotation_rad, limits.max_rotation_rad);
  return a;
}

sb::Action with_noise(sb::Action a, std::mt19937_64& rng, double sigma_m, double sigma_rad,
                      const sb::CartesianControllerConfig& limits) {
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 3; ++i) a[i] += sigma_m * n(rng);
  for (int i = 3; i < 6; ++i) a[i] += sigma_rad * n(rng);
  return clipped(a, limits);
}

// A label a policy may be trained on: finite, inside the expert's own limits (under the controller's
// clamps), gripper exactly 0 or 1.
bool label_ok(const sb::Action& a, const sb::ExpertConfig& c) {
  for (double v : a)
    if (!std::isfinite(v)) return false;
  for (int i = 0; i < 3; ++i)
    if (std::abs(a[i]) > c.max_step_m + 1e-12) return false;
  for (int i = 3; i < 6; ++i)
    if (std::abs(a[i]) > c.max_rot_rad + 1e-12) return false;
  return a[6] == 0.0 || a[6] == 1.0;
}

struct Outcome {
  sb::EpisodeInfo episode;
  sb::TaskEvents events;
  int steps = 0;
  int labels = 0;
  int bad_labels = 0;
  int recoveries = 0;
  std::string last_phase;
};

// What is executed at a step: `label` is the expert's action for this state, or null while another
// actor drives (the expert is not asked then: it is handed the state only at the take-over).
using Executor = std::function<sb::Action(int step, const sb::SimObservation& obs, const sb::Action* label)>;

// SPACEVLA_REPLAN_TRACE=1: one line per step (debugging).
void trace(const sb::Simulator& sim, int step, const sb::ScriptedExpert& expert, const sb::Action& l,
           const sb::Action& x) {
  const sb::SimObservation& obs = sim.observation();
  const sb::TaskStepInput in = sb::task_step_input(sim.model(), sim.data(), sim.indices());
  const Vector3d t = obs.T_world_tcp.translation(), o = obs.T_world_object.translation();
  std::printf("  %3d %-10s label(%+.3f %+.3f %+.3f | %+.3f %+.3f %+.3f | %.0f) exec(%+.3f %+.3f %+.3f | %.0f) "
              "tcp(%.3f %.3f %.3f) obj(%.3f %.3f %.3f) open %.2f pads %d%d prev re %d sp %d\n",
              step, expert.phase_name(), l[0], l[1], l[2], l[3], l[4], l[5], l[6], x[0], x[1], x[2], x[6], t.x(), t.y(),
              t.z(), o.x(), o.y(), o.z(), obs.gripper_opening, in.left_pad_contact, in.right_pad_contact,
              sim.last_step().target_reanchored, sim.last_step().speed_limited);
  const mjModel* m = sim.model();
  const mjData* d = sim.data();
  const Eigen::Matrix3d R = obs.T_world_tcp.linear();
  std::printf("      tool z (%+.3f %+.3f %+.3f) y (%+.3f %+.3f %+.3f) exec rot (%+.3f %+.3f %+.3f)\n", R(0, 2), R(1, 2), R(2, 2),
              R(0, 1), R(1, 1), R(2, 1), x[3], x[4], x[5]);
  std::printf("      q");
  for (double q : obs.joint_positions_rad) std::printf(" %+.3f", q);
  std::printf("\n");
  for (int i = 0; i < d->ncon; ++i) {
    const char* n1 = mj_id2name(m, mjOBJ_GEOM, d->contact[i].geom1);
    const char* n2 = mj_id2name(m, mjOBJ_GEOM, d->contact[i].geom2);
    const int b1 = m->geom_bodyid[d->contact[i].geom1], b2 = m->geom_bodyid[d->contact[i].geom2];
    if (b1 == sim.indices().object_body && b2 == sim.indices().table_body) continue;
    if (b2 == sim.indices().object_body && b1 == sim.indices().table_body) continue;
    std::printf("      contact %s / %s\n", n1 ? n1 : "?", n2 ? n2 : "?");
  }
}

// The local loop: reset, then per step (until the Simulator's task monitor says done or kMaxSteps)
// the expert labels the state from `expert_from` on, and `execute` says what the robot does.
// expert_override: the expert's configuration instead of expert_config(plan_from_measured, funnel).
Outcome run_loop(uint64_t seed, bool plan_from_measured, int expert_from, const Executor& execute, bool funnel = false,
                 const sb::ExpertConfig* expert_override = nullptr) {
  sb::Simulator& sim = simulator();
  sb::EpisodeConfig config;
  config.seed = seed;
  config.width = config.height = 16;
  const sb::SimObservation* obs = &sim.reset(config);
  const sb::ExpertConfig ecfg = expert_override ? *expert_override : expert_config(plan_from_measured, funnel);
  sb::ScriptedExpert expert(sim.model(), sim.indices(), sb::expert_grasp_for(sim.model(), sim.indices(), sim.episode().affordance),
                            sim.episode().anchors.p_world_place, ecfg);
  expert.set_controller(&sim.controller());
  Outcome out;
  out.episode = sim.episode();
  for (int step = 0; step < kMaxSteps && !obs->events.done; ++step) {
    sb::Action label{};
    const bool expert_turn = step >= expert_from;
    if (expert_turn) {
      label = expert.act(sim.data());
      ++out.labels;
      out.bad_labels += !label_ok(label, ecfg);
    }
    const sb::Action executed = execute(step, *obs, expert_turn ? &label : nullptr);
    if (std::getenv("SPACEVLA_REPLAN_TRACE")) trace(sim, step, expert, label, executed);
    obs = &sim.step(executed);
    ++out.steps;
  }
  out.events = obs->events;
  out.recoveries = expert.recoveries();
  out.last_phase = expert.phase_name();
  return out;
}

struct Tally {
  int n = 0, ok = 0, bad_labels = 0, labels = 0, recoveries = 0;
  void add(const Outcome& o, bool success) {
    ++n;
    ok += success;
    bad_labels += o.bad_labels;
    labels += o.labels;
    recoveries += o.recoveries;
  }
  double rate() const { return n ? static_cast<double>(ok) / n : 0; }
};

void print(const char* what, bool measured, uint64_t seed, const Outcome& o, bool success) {
  std::printf("%-9s %-8s seed %4llu %-8s %-12s: %s place %.4f m, steps %3d, phase %-10s, recoveries %d\n", what,
              measured ? "measured" : "default", static_cast<unsigned long long>(seed), o.episode.object.c_str(),
              o.episode.affordance.c_str(), success ? "OK  " : "FAIL", o.events.place_distance_m, o.steps,
              o.last_phase.c_str(), o.recoveries);
}

void summary(const char* what, bool measured, const Tally& t) {
  std::printf("%s, %s mode: %d / %d = %.1f %% place success; labels %d (%d outside the limits); recoveries %d\n", what,
              measured ? "plan_from_measured" : "default", t.ok, t.n, 100.0 * t.rate(), t.labels, t.bad_labels,
              t.recoveries);
}

// --- DART ------------------------------------------------------------------------------------------
constexpr double kDartSigma_m = 0.003;
constexpr double kDartSigma_rad = 0.02;

Tally dart(int n, bool measured) {
  Tally t;
  for (int i = 0; i < n; ++i) {
    const uint64_t seed = kFirstSeed + i;
    if (skip_seed(seed)) continue;
    std::mt19937_64 rng(seed * 7919 + 1);
    const sb::CartesianControllerConfig limits;
    const Outcome o = run_loop(seed, measured, 0, [&](int, const sb::SimObservation&, const sb::Action* label) {
      return with_noise(*label, rng, kDartSigma_m, kDartSigma_rad, limits);  // gripper untouched
    });
    t.add(o, o.events.place_success);
    print("DART", measured, seed, o, o.events.place_success);
  }
  summary("DART (3 mm, 0.02 rad per component)", measured, t);
  return t;
}

// --- hand-over -------------------------------------------------------------------------------------
// Another actor first: 15-30 steps of a noisy walk (~1 cm per step) towards a seeded point 3-12 cm
// above the object's top and up to 8 cm beside it, the tool turning at random (0.03 rad per
// component), the gripper closed over a random part of the walk in half of the episodes (half of
// those hand over with the gripper closed). Then the
// expert, handed that state, finishes the task.
Tally hand_over(int n, bool measured) {
  Tally t;
  for (int i = 0; i < n; ++i) {
    const uint64_t seed = kFirstSeed + i;
    if (skip_seed(seed)) continue;
    std::mt19937_64 rng(seed * 104729 + 3);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const int walk_steps = 15 + static_cast<int>(rng() % 16);
    const bool closes = u(rng) < 0.5;
    // Closed over a random part of the walk, half of the time still closed at the take-over.
    const int close_from = static_cast<int>(rng() % walk_steps);
    const int close_to = u(rng) < 0.5 ? walk_steps : close_from + 3 + static_cast<int>(rng() % 12);
    const Vector3d offset(0.16 * u(rng) - 0.08, 0.16 * u(rng) - 0.08, 0.03 + 0.09 * u(rng));
    const sb::CartesianControllerConfig limits;
    const Outcome o = run_loop(seed, measured, walk_steps, [&](int step, const sb::SimObservation& obs, const sb::Action* label) {
      if (label) return *label;
      // The object's top: its frame origin is at the bottom, its centre site at half its height.
      const mjData* d = simulator().data();
      const int c = simulator().indices().object_center_site;
      const double top_z = 2 * d->site_xpos[3 * c + 2] - obs.T_world_object.translation().z();
      const Vector3d goal(obs.T_world_object.translation().x() + offset.x(),
                          obs.T_world_object.translation().y() + offset.y(), top_z + offset.z());
      Vector3d toward = goal - obs.T_world_tcp.translation();
      if (toward.norm() > 0.007) toward *= 0.007 / toward.norm();
      sb::Action a{toward.x(), toward.y(), toward.z(), 0, 0, 0, 1};
      a = with_noise(a, rng, 0.004, 0.03, limits);
      a[6] = closes && step >= close_from && step < close_to ? 0.0 : 1.0;
      return a;
    });
    t.add(o, o.events.place_success);
    print("hand-over", measured, seed, o, o.events.place_success);
  }
  summary("hand-over after 15-30 steps of another actor", measured, t);
  return t;
}

// --- relabel (DAgger) ------------------------------------------------------------------------------
// funnel: the labeller's funnel (ExpertConfig::funnel) on.
Tally relabel(int n, bool measured, bool funnel = false) {
  Tally t;
  for (int i = 0; i < n; ++i) {
    const uint64_t seed = kFirstSeed + i;
    if (skip_seed(seed)) continue;
    std::mt19937_64 rng(seed * 15485863 + 5);
    std::bernoulli_distribution expert_executes(0.5);
    const sb::CartesianControllerConfig limits;
    const Outcome o = run_loop(seed, measured, 0, [&](int, const sb::SimObservation&, const sb::Action* label) {
      return expert_executes(rng) ? *label : with_noise(*label, rng, 0.01, 0.05, limits);
    }, funnel);
    t.add(o, o.events.place_success);
    print("relabel", measured, seed, o, o.events.place_success);
  }
  summary("relabel: half the steps the label + noise (1 cm, 0.05 rad per component)", measured, t);
  return t;
}

// --- drop recovery ---------------------------------------------------------------------------------
struct DropOutcome {
  bool dropped = false;     // the object was carried and fell when the gripper was forced open
  bool regrasped = false;   // the expert went back for it (a recovery)
  bool success = false;     // then placed it: place success by a task monitor started after the drop
  Outcome o;
};

constexpr int kForcedOpenSteps = 4;

DropOutcome drop_recovery(uint64_t seed, bool measured) {
  sb::Simulator& sim = simulator();
  sb::EpisodeConfig config;
  config.seed = seed;
  config.width = config.height = 16;
  const sb::SimObservation* obs = &sim.reset(config);
  const double rest_z = obs->T_world_object.translation().z();
  const sb::ExpertConfig ecfg = expert_config(measured);
  sb::ScriptedExpert expert(sim.model(), sim.indices(), sb::expert_grasp_for(sim.model(), sim.indices(), sim.episode().affordance),
                            sim.episode().anchors.p_world_place, ecfg);
  expert.set_controller(&sim.controller());
  DropOutcome r;
  r.o.episode = sim.episode();
  // Judges the task from the drop on (the Simulator's monitor ends the episode once the dropped
  // object has rested for a second).
  sb::TaskMonitor monitor;
  sb::TaskRules rules = sim.options().rules;
  rules.time_limit_s = 1e9;  // the step bound below limits the episode
  rules.table_x_min_m = sb::kTableFramePos[0] - sb::kTableHalfExtent[0];
  rules.table_x_max_m = sb::kTableFramePos[0] + sb::kTableHalfExtent[0];
  rules.table_y_min_m = sb::kTableFramePos[1] - sb::kTableHalfExtent[1];
  rules.table_y_max_m = sb::kTableFramePos[1] + sb::kTableHalfExtent[1];
  int forced_left = -1;  // -1: not yet dropped; then the forced-open steps left; 0: after
  int after = 0;
  for (int step = 0; step < 2 * kMaxSteps; ++step) {
    if (forced_left < 0 && obs->events.done) break;  // finished without ever carrying
    sb::Action a = expert.act(sim.data());
    ++r.o.labels;
    r.o.bad_labels += !label_ok(a, ecfg);
    if (forced_left < 0 && expert.phase() == sb::ExpertPhase::kCarry &&
        obs->T_world_object.translation().z() - rest_z >= 0.05) {
      forced_left = kForcedOpenSteps;
      r.dropped = true;
    }
    if (forced_left > 0) {
      a[6] = 1.0;  // forced open: the object falls
      if (--forced_left == 0) monitor.reset(sim.episode().anchors, rest_z, rules);
    }
    obs = &sim.step(a);
    ++r.o.steps;
    if (r.dropped && forced_left == 0) {
      const sb::TaskEvents& ev = monitor.update(sb::task_step_input(sim.model(), sim.data(), sim.indices()));
      if (++after > kMaxSteps || ev.done) break;
    }
  }
  r.o.events = monitor.events();
  r.o.recoveries = expert.recoveries();
  r.o.last_phase = expert.phase_name();
  r.regrasped = r.o.recoveries > 0;
  r.success = r.dropped && r.o.events.place_success;
  return r;
}

Tally drop(int n, bool measured, int* dropped_count) {
  Tally t;
  *dropped_count = 0;
  for (int i = 0; i < n; ++i) {
    const uint64_t seed = kFirstSeed + i;
    if (skip_seed(seed)) continue;
    const DropOutcome d = drop_recovery(seed, measured);
    if (!d.dropped) {
      std::printf("drop      seed %4llu: never carried, skipped\n", static_cast<unsigned long long>(seed));
      continue;
    }
    ++*dropped_count;
    t.add(d.o, d.success);
    print("drop", measured, seed, d.o, d.success);
  }
  summary("drop during the carry (gripper forced open 4 steps), then re-grasp and place", measured, t);
  return t;
}

}  // namespace

// Short versions (a few seeds, the default run). Seeds 1000..: mug handle/rim, saucepan, thermos.
TEST(ExpertReplan, DartNoiseStillCompletesTheTask) {
  const Tally t = dart(4, true);
  EXPECT_GE(t.ok, 3);
  EXPECT_EQ(t.bad_labels, 0);
}

TEST(ExpertReplan, TakesOverFromAnotherActorsState) {
  const Tally t = hand_over(4, true);
  EXPECT_GE(t.ok, 3);
  EXPECT_EQ(t.bad_labels, 0);
}

TEST(ExpertReplan, RelabelsStatesItDoesNotDrive) {
  const Tally t = relabel(4, true);
  EXPECT_GE(t.ok, 3);
  EXPECT_EQ(t.bad_labels, 0);
}

TEST(ExpertReplan, RegraspsADroppedObject) {
  int dropped = 0;
  const Tally t = drop(4, true, &dropped);
  EXPECT_GE(dropped, 3);
  EXPECT_GE(t.recoveries, t.n);  // every drop was noticed
  EXPECT_GE(t.ok, 2);
  EXPECT_EQ(t.bad_labels, 0);
}

// The side grasps' tilt (docs/DESIGN.md §3): from the same start pose, the tool tilts down to the
// side pitch the same way whichever way the handle faces, in both modes; the turn about world z that
// follows is what differs. Before the closing axis's sign was chosen on the tilt pose, handles facing
// away from the tilt direction added a half turn about the tool axis, and the first steps' rotation
// labels switched between unrelated axes (8 steps: [+0.30 +0.01 +0.01] rad against [-0.07 +0.42 -0.43],
// cosine -0.2). The rehearsal is off here so that every episode tilts the same direction (radial +
// 90 deg). The first steps also follow the radial direction as the tcp moves towards each handle's
// pre-grasp point, a yaw of about +-0.1 rad in 8 steps; with the tool pitched 40 deg the tilt is 50
// deg instead of 90, so that yaw weighs more: cosines 0.962-0.969 against the first episode's.
TEST(ExpertReplan, SideGraspsTiltTheSameWayWhateverTheHandlesDirection) {
  sb::Simulator& sim = simulator();
  for (const bool measured : {false, true}) {
    std::vector<Vector3d> tilts;
    std::vector<double> handle_dirs;
    for (uint64_t seed = kFirstSeed; seed < kFirstSeed + 60 && tilts.size() < 6; ++seed) {
      sb::EpisodeConfig config;
      config.seed = seed;
      config.width = config.height = 16;
      sim.reset(config);
      sb::ExpertConfig ecfg = expert_config(measured);
      ecfg.rehearse_side_grasps = false;
      const sb::ExpertGrasp grasp = sb::expert_grasp_for(sim.model(), sim.indices(), sim.episode().affordance);
      const Eigen::Isometry3d T_world_grasp = sb::object_pose(sim.episode().spec) * grasp.T_object_grasp;
      if (std::abs(T_world_grasp.linear()(2, 2)) >= 0.7) continue;  // top-down (the expert's kSideToolZ)
      sb::ScriptedExpert expert(sim.model(), sim.indices(), grasp, sim.episode().anchors.p_world_place, ecfg);
      expert.set_controller(&sim.controller());
      Vector3d rot = Vector3d::Zero();
      for (int step = 0; step < 8; ++step) {
        const sb::Action a = expert.act(sim.data());
        EXPECT_STREQ(expert.phase_name(), "transit") << "seed " << seed;
        rot += Vector3d(a[3], a[4], a[5]);
        sim.step(a);
      }
      tilts.push_back(rot);
      handle_dirs.push_back(std::atan2(T_world_grasp.linear()(1, 2), T_world_grasp.linear()(0, 2)));
    }
    ASSERT_GE(tilts.size(), 4u) << "too few side grasps among the seeds";
    const auto [lo, hi] = std::minmax_element(handle_dirs.begin(), handle_dirs.end());
    EXPECT_GT(*hi - *lo, 1.5) << "the handles should face different ways";
    // The same axis; how far 8 steps get varies, since a step that the controller cannot execute
    // within its speed limits is shrunk, translation and rotation together.
    for (const Vector3d& t : tilts) {
      EXPECT_GT(t.norm(), 0.2) << (measured ? "measured" : "default") << " mode: the tool tilts";
      EXPECT_GT(t.normalized().dot(tilts[0].normalized()), 0.95)
          << (measured ? "measured" : "default") << " mode: tilt " << t.transpose() << " against " << tilts[0].transpose();
    }
  }
}

// In the default mode the expert plans from its own commands: it does not notice a drop.
TEST(ExpertReplan, DefaultModeIsTheDefaultAndIgnoresADrop) {
  const sb::ExpertConfig c;
  EXPECT_FALSE(c.plan_from_measured);
  EXPECT_FALSE(c.funnel);  // collect's DART expert (plan_from_measured) keeps its labels: datasets resume byte for byte
  const DropOutcome d = drop_recovery(kFirstSeed, false);
  ASSERT_TRUE(d.dropped);
  EXPECT_EQ(d.o.recoveries, 0);
  EXPECT_FALSE(d.success);
}

// The ~30-seed figures (seeds 1000-1029), the new mode against the default one where that compares
// anything. Measured 2026-12-15 (x86-64, Release): DART 27 / 30 (default mode 23 / 30); hand-over
// 29 / 30 (default 29 / 30: it adopts the measured tcp at its first act(), and the walk rarely
// leaves it where that matters); relabel 24 / 30 (default 10 / 30); drop 26 / 30 (default 0 / 30:
// it goes on carrying nothing). The failures are side grasps (mug handle, pot handles, thermos
// body), where noise during the tool's tilt to horizontal and its turn about z drives the UR3
// through its elbow or wrist singularity (the damped IK then folds the arm or crawls), and mug rims
// wedged askew in the open gripper. The thresholds sit at (DART: the 90 %) or just under
// these figures. Re-measured 2026-12-21 after the side grasps' closing-axis sign moved to the tilt
// pose: DART 28 / 30 (default 23), relabel 26 / 30 (default 11), hand-over 29, drop 26, clean 30.
// And 2026-12-25 with the side handles pitched 40 deg (ExpertConfig::side_pitch_rad): DART 28,
// relabel 27, hand-over 29, drop 25, clean 30 (the new mode; in a first try that pitched the thermos
// body too, its two body seeds 1009 and 1018 failed in every mode, stuck at transit height).
TEST(ExpertReplanSlow, DartNoise) {
  const int n = slow_episode_count();
  const Tally old_mode = dart(n, false), new_mode = dart(n, true);
  EXPECT_GE(new_mode.rate(), 0.90);
  EXPECT_GT(new_mode.ok, old_mode.ok);
  EXPECT_EQ(new_mode.bad_labels, 0);
}

TEST(ExpertReplanSlow, HandOver) {
  const Tally t = hand_over(slow_episode_count(), true);
  EXPECT_GE(t.rate(), 0.90);
  EXPECT_EQ(t.bad_labels, 0);
}

TEST(ExpertReplanSlow, Relabel) {
  const int n = slow_episode_count();
  const Tally old_mode = relabel(n, false), new_mode = relabel(n, true);
  EXPECT_GE(new_mode.rate(), 0.75);
  EXPECT_GT(new_mode.ok, 2 * old_mode.ok);
  EXPECT_EQ(new_mode.bad_labels, 0);
}

TEST(ExpertReplanSlow, DropRecovery) {
  const int n = slow_episode_count();
  int dropped = 0;
  const Tally t = drop(n, true, &dropped);
  EXPECT_GE(dropped, n * 9 / 10);
  EXPECT_GE(t.recoveries, t.n * 9 / 10);  // drops noticed (a wedged rim may not fall)
  EXPECT_GE(t.rate(), 0.80);
  EXPECT_EQ(t.bad_labels, 0);
}

// Without noise or another actor the new mode still does the task (its clean figure).
TEST(ExpertReplanSlow, CleanEpisodes) {
  const int n = slow_episode_count();
  Tally t;
  for (int i = 0; i < n; ++i) {
    const uint64_t seed = kFirstSeed + i;
    if (skip_seed(seed)) continue;
    const Outcome o = run_loop(seed, true, 0, [](int, const sb::SimObservation&, const sb::Action* label) { return *label; });
    t.add(o, o.events.place_success);
    print("clean", true, seed, o, o.events.place_success);
  }
  summary("clean (the expert's own actions)", true, t);
  EXPECT_GE(t.rate(), 0.90);
  EXPECT_EQ(t.bad_labels, 0);
}

// --- the funnel (DAgger's labeller) ----------------------------------------------------------------
// A learned policy comes down next to the grasp instead of along the way in. The state: the expert
// (plan_from_measured, no funnel) drives a top-down grasp until its approach is under way, then
// another actor pushes the tcp sideways, 7 mm per step, until it is 2 cm off the approach segment:
// beyond off_path_m, within the funnel's cone. A fresh labeller handed that state says "back up"
// without the funnel and "on down to the grasp" with it; the funnel expert then finishes the task
// from there (its labels are actions that work, not only a different direction).
TEST(ExpertReplan, FunnelLabelsASideStepNearTheGraspAsApproachNotRise) {
  sb::Simulator& sim = simulator();
  const std::vector<uint64_t> seeds = top_down_seeds(2);
  ASSERT_EQ(seeds.size(), 2u) << "fewer than two top-down grasps among the seeds";
  for (uint64_t seed : seeds) {
    const sb::SimObservation* obs = &reset_small(seed);
    const sb::ExpertGrasp grasp = sb::expert_grasp_for(sim.model(), sim.indices(), sim.episode().affordance);
    SCOPED_TRACE("seed " + std::to_string(seed) + " " + sim.episode().object + " " + sim.episode().affordance);
    sb::ExpertConfig plain = expert_config(true);
    plain.max_step_m = 0.007;  // the demonstrations' step (collect's expert_step_m)
    sb::ScriptedExpert driver(sim.model(), sim.indices(), grasp, sim.episode().anchors.p_world_place, plain);
    driver.set_controller(&sim.controller());
    auto grasp_pose = [&](Vector3d* approach) {
      const Eigen::Isometry3d T_world_grasp = obs->T_world_object * grasp.T_object_grasp;
      *approach = T_world_grasp.linear().col(2);
      return Vector3d(T_world_grasp.translation() - grasp.depth_m * *approach);
    };
    int step = 0;
    for (; step < kMaxSteps; ++step) {
      const sb::Action a = driver.act(sim.data());
      Vector3d approach;
      const Vector3d p_grasp = grasp_pose(&approach);
      if (driver.phase() == sb::ExpertPhase::kApproach &&
          (obs->T_world_tcp.translation() - p_grasp).dot(approach) < 0.04)
        break;  // 4 cm to go (3.3-4 at 7 mm per step)
      obs = &sim.step(a);
    }
    ASSERT_LT(step, kMaxSteps) << "the expert's approach never got within 4 cm of the grasp";
    Vector3d approach;
    const Vector3d p_grasp = grasp_pose(&approach);
    const Vector3d side = approach.cross(Vector3d::UnitX()).normalized();
    for (int i = 0; i < 3; ++i) obs = &sim.step(sb::Action{0.007 * side.x(), 0.007 * side.y(), 0.007 * side.z(), 0, 0, 0, 1});
    for (int i = 0; i < 3; ++i) obs = &sim.step(sb::Action{0, 0, 0, 0, 0, 0, 1});  // settle
    const Vector3d rel = obs->T_world_tcp.translation() - p_grasp;
    const double lateral = (rel - rel.dot(approach) * approach).norm();
    ASSERT_GT(lateral, plain.off_path_m);
    ASSERT_LT(lateral, 0.03);

    sb::ScriptedExpert without(sim.model(), sim.indices(), grasp, sim.episode().anchors.p_world_place, plain);
    sb::ExpertConfig funnel = plain;
    funnel.funnel = true;
    sb::ScriptedExpert with(sim.model(), sim.indices(), grasp, sim.episode().anchors.p_world_place, funnel);
    with.set_controller(&sim.controller());
    const sb::Action up = without.act(sim.data());
    const sb::Action in = with.act(sim.data());
    EXPECT_GT(up[2], 0.0) << "without the funnel: back up (" << without.phase_name() << ")";
    EXPECT_STREQ(with.phase_name(), "approach");
    EXPECT_LT(in[2], 0.0);
    const Vector3d move(in[0], in[1], in[2]);
    EXPECT_GT(move.normalized().dot((p_grasp - obs->T_world_tcp.translation()).normalized()), 0.9)
        << "with the funnel: straight on to the grasp pose";
    EXPECT_EQ(in[6], 1.0);

    // The funnel expert drives from here: it grasps and places.
    for (int k = 0; k < kMaxSteps && !obs->events.done; ++k) obs = &sim.step(with.act(sim.data()));
    EXPECT_TRUE(obs->events.grasp_success) << "grasp point " << obs->events.grasp_distance_m << " m from the anchor";
    EXPECT_TRUE(obs->events.place_success) << "object " << obs->events.place_distance_m << " m from the place anchor";
  }
}

// The funnel keeps the expert a labeller whose labels also work when executed: the DAgger-shaped
// relabel run (half the steps with large noise, seeds 1000-1003) still completes the task.
TEST(ExpertReplan, FunnelLabelsStillCompleteTheTask) {
  const Tally t = relabel(4, true, true);
  EXPECT_GE(t.ok, 3) << t.ok << " / " << t.n;
  EXPECT_EQ(t.bad_labels, 0);
}

// A learned policy lifts the object on its way to the place point and lowers it there, never holding
// it at the expert's lift goal (10 cm straight above the grasp). The state: the expert
// (plan_from_measured) grasps a top-down object and lifts it until it is 6.5 cm up; then another
// actor, holding the gripper closed, carries it at that height over the place point (7 mm per step)
// and lowers it to 1 cm above the table. Two labellers watched every step from the start: without
// the funnel its phase is still "lift" there (its goal: back up above the grasp); with the funnel it
// is lowering (the rollout traces of the thermos cap: docs/DESIGN.md section 3), and driving from
// there it places the object.
TEST(ExpertReplan, FunnelLabelsACarryThatSkippedTheLiftAsLowering) {
  sb::Simulator& sim = simulator();
  const std::vector<uint64_t> seeds = top_down_seeds(2);
  ASSERT_EQ(seeds.size(), 2u) << "fewer than two top-down grasps among the seeds";
  for (uint64_t seed : seeds) {
    const sb::SimObservation* obs = &reset_small(seed);
    const sb::ExpertGrasp grasp = sb::expert_grasp_for(sim.model(), sim.indices(), sim.episode().affordance);
    SCOPED_TRACE("seed " + std::to_string(seed) + " " + sim.episode().object + " " + sim.episode().affordance);
    const Vector3d p_place = sim.episode().anchors.p_world_place;
    sb::ExpertConfig plain = expert_config(true);
    plain.max_step_m = 0.007;  // the demonstrations' step (collect's expert_step_m)
    sb::ExpertConfig funnel = plain;
    funnel.funnel = true;
    sb::ScriptedExpert driver(sim.model(), sim.indices(), grasp, p_place, plain);
    sb::ScriptedExpert without(sim.model(), sim.indices(), grasp, p_place, plain);
    sb::ScriptedExpert with(sim.model(), sim.indices(), grasp, p_place, funnel);
    for (sb::ScriptedExpert* e : {&driver, &without, &with}) e->set_controller(&sim.controller());
    sb::Action label_without{}, label_with{};
    auto step = [&](const sb::Action& a) {
      obs = &sim.step(a);
      label_without = without.act(sim.data());
      label_with = with.act(sim.data());
    };
    label_without = without.act(sim.data());
    label_with = with.act(sim.data());
    int k = 0;
    for (; k < kMaxSteps && obs->T_world_object.translation().z() < 0.065; ++k) step(driver.act(sim.data()));
    ASSERT_LT(k, kMaxSteps) << "the expert never lifted the object 6.5 cm";
    ASSERT_EQ(driver.phase(), sb::ExpertPhase::kLift);
    // Carried at this height until the footprint (the centre site, the object upright) is over the point.
    const int centre = sim.indices().object_center_site;
    auto footprint_to_place = [&]() {
      const double* c = sim.data()->site_xpos + 3 * centre;
      return Vector3d(p_place.x() - c[0], p_place.y() - c[1], 0.0);
    };
    for (k = 0; k < 120 && footprint_to_place().norm() > 0.002; ++k) {
      Vector3d d = footprint_to_place();
      if (d.norm() > 0.007) d *= 0.007 / d.norm();
      step(sb::Action{d.x(), d.y(), 0, 0, 0, 0, 0});
    }
    ASSERT_LT(footprint_to_place().norm(), 0.004) << "the carry did not get over the place point";
    EXPECT_STREQ(without.phase_name(), "lift");
    EXPECT_STRNE(with.phase_name(), "lift");
    // Down to 1 cm above the table, then a few steps still.
    for (k = 0; k < 60 && obs->T_world_object.translation().z() > 0.01; ++k) {
      const double dz = std::max(-0.007, 0.01 - obs->T_world_object.translation().z());
      step(sb::Action{0, 0, dz, 0, 0, 0, 0});
    }
    for (k = 0; k < 3; ++k) step(sb::Action{0, 0, 0, 0, 0, 0, 0});
    ASSERT_NEAR(obs->T_world_object.translation().z(), 0.01, 0.004);
    ASSERT_FALSE(obs->events.done);
    EXPECT_STREQ(without.phase_name(), "lift") << "without the funnel: still lifting (the bug this guards)";
    EXPECT_GT(label_without[2], 0.0) << "without the funnel: up";
    EXPECT_STREQ(with.phase_name(), "lower");
    EXPECT_LT(label_with[2], 0.0) << "with the funnel: on down";
    EXPECT_EQ(label_with[6], 0.0);

    // The funnel labeller drives from here: it puts the object down on the point and lets go.
    for (k = 0; k < kMaxSteps && !obs->events.done; ++k) obs = &sim.step(with.act(sim.data()));
    EXPECT_TRUE(obs->events.place_success) << "object " << obs->events.place_distance_m << " m from the place anchor";
  }
}

// The last 2 cm of a placement under DART noise (collect's, 3 mm and 0.02 rad per component). The
// thermos hangs from its cap far above its footprint and swings: with the default place_align_tol_m
// (5 mm) the expert shuffles it sideways, no descent, for most of those steps, a state whose label
// a policy cannot read from the image (the thermos hides the blue mark; docs/DESIGN.md section 3).
// With 1 cm (collect --place-tolerance 0.01) it descends and lets go, and still places it.
TEST(ExpertReplan, APlaceToleranceOfACentimetreEndsTheThermossSidewaysShuffle) {
  sb::Simulator& sim = simulator();
  std::vector<uint64_t> seeds;
  for (uint64_t seed = kFirstSeed; seed < kFirstSeed + 60 && seeds.size() < 3; ++seed) {
    reset_small(seed);
    if (sim.episode().object == "thermos" && sim.episode().affordance == "cap") seeds.push_back(seed);
  }
  ASSERT_EQ(seeds.size(), 3u) << "fewer than 3 thermos-cap episodes among the seeds";
  int shuffle[2] = {0, 0}, placed[2] = {0, 0};
  const double tolerance_m[2] = {sb::ExpertConfig{}.place_align_tol_m, 0.01};
  for (int k = 0; k < 2; ++k) {
    sb::ExpertConfig c = expert_config(true);
    c.max_step_m = 0.007;  // collect's
    c.place_align_tol_m = tolerance_m[k];
    for (uint64_t seed : seeds) {
      std::mt19937_64 rng(seed * 7919 + 1);
      const sb::CartesianControllerConfig limits;
      int steps = 0;
      const Outcome o = run_loop(seed, true, 0, [&](int, const sb::SimObservation& obs, const sb::Action* label) {
        const double up_m = obs.T_world_object.translation().z();  // the object frame's origin is its bottom
        const bool sideways = (*label)[2] == 0.0 && std::hypot((*label)[0], (*label)[1]) > 1e-4;
        steps += (*label)[6] == 0.0 && up_m > 0.001 && up_m < 0.02 && sideways;
        return with_noise(*label, rng, kDartSigma_m, kDartSigma_rad, limits);
      }, false, &c);
      print(k ? "tol 1 cm" : "tol 5 mm", true, seed, o, o.events.place_success);
      std::printf("          sideways steps in the last 2 cm: %d\n", steps);
      shuffle[k] += steps;
      placed[k] += o.events.place_success;
    }
  }
  EXPECT_GE(shuffle[0], 3 * 3) << "the default tolerance: the shuffle this test is about";
  EXPECT_LE(2 * shuffle[1], shuffle[0]) << "1 cm: at most half the sideways steps";
  EXPECT_EQ(placed[1], 3) << "1 cm: every thermos placed";
}
