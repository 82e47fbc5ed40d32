// One expert episode in the Simulator: reset, then per control step observe -> ScriptedExpert::act
// -> Simulator::step until the task monitor says done or max_steps actions, calling back with every
// observation and the action taken from it. The one episode loop: the expert's test measures its
// success rate with it, collect records demonstrations with it, the demo shows one.
//
// Beyond the task rules it watches for a disturbed object: one that moved more than
// kDisturbance_m or turned more than kDisturbance_rad from its initial pose before the pads closed
// on it (e.g. the arm knocked it over on its way). The rules may still score such an episode, but it
// is not a demonstration to learn from; clean_success() says both.
#pragma once

#include <functional>
#include <string>

#include "spacevla/sim_backend/expert.hpp"
#include "spacevla/sim_backend/label_motion.hpp"
#include "spacevla/sim_backend/simulator.hpp"

namespace spacevla::sim_backend {

inline constexpr double kDisturbance_m = 0.01;
inline constexpr double kDisturbance_rad = 0.1;

struct ExpertStep {
  const SimObservation& obs;
  Action action{};          // what the expert returned for obs (then executed)
  bool has_action = false;  // false on the final observation (done or the step limit)
  const char* expert_phase = "";
};

struct ExpertRolloutResult {
  TaskEvents events;
  int steps = 0;  // actions executed
  std::string last_phase;
  bool disturbed_before_grasp = false;
  int clamped_steps = 0;     // actions the controller had to clamp (the expert stays inside the limits)
  int reanchored_steps = 0;  // steps whose target the controller re-anchored (out of reach)
  int speed_limited_steps = 0;  // steps whose joint motion the controller scaled down
  LabelMotionTracker label_motion;  // every action against the tcp motion that followed it
  int max_contacts = 0;           // most contacts in any observed state (the model's nconmax bounds it)
  int max_constraint_rows = 0;    // most constraint rows (njmax bounds them)
  bool clean_success() const { return events.place_success && !disturbed_before_grasp; }
  // Every action executed as given (none clamped, joint-speed scaled or re-anchored), so each is
  // the motion that followed it; the expert sends an unexecutable step only when no fraction of it
  // is executable (a goal past the reach), and collect re-draws such a demonstration.
  bool actions_executed_as_given() const {
    return clamped_steps == 0 && speed_limited_steps == 0 && reanchored_steps == 0;
  }
};

// sim.reset(config), then the loop. on_step is called for every observation (the first right after
// the reset) before its action is executed; the Simulator may be inspected but not stepped from it.
ExpertRolloutResult rollout_expert(Simulator& sim, const EpisodeConfig& config, const ExpertConfig& expert_config,
                                   int max_steps, const std::function<void(const ExpertStep&)>& on_step = {});

}  // namespace spacevla::sim_backend
