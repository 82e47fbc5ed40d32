// The one episode loop (collect, the demo, DAgger, eval): for a Simulator episode and any action
// source, per control step in this fixed order
//
//     observe -> mark (anchor server: the step's masks composited into the frame)
//             -> act (the actor on the MARKED frame; a labeller, when given, labels the same step)
//             -> on_step(record) -> step (the executed action, DART noise added when asked)
//
// with an explicit begin (reset, the marker's scene and anchors, the sources' begin) and end (the
// marker's scene deleted). The task stage comes from one place: PRE_GRASP until the task monitor
// reports the grasp done, POST_GRASP from that observation on (latched); the same stage reaches the
// anchor server (it retires the grasp anchor) and the actor.
//
// Failures end the episode, never the process: a throwing act() (a policy's DEADLINE_EXCEEDED, an
// invalid action), a failing mark (anchor server unreachable: every call carries mark_deadline) or a
// failing step return an outcome with the reason and the error's text; the runner is reusable right
// after. What is the caller's own doing propagates: reset's std::invalid_argument for a bad
// EpisodeConfig (naming the field), and exceptions from its callbacks (on_step, on_begin), after the
// marker's scene is ended.
//
// Beyond the task rules it watches for a disturbed object: one that moved more than
// kDisturbance_m or turned more than kDisturbance_rad from its initial pose before the pads closed
// on it (e.g. the arm knocked it over on its way). The rules may still score such an episode, but it
// is not a demonstration to learn from; clean_success() says both.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "spacevla/loop/action_source.hpp"
#include "spacevla/loop/anchor_marker.hpp"
#include "spacevla/loop/label_motion.hpp"
#include "spacevla/sim_backend/simulator.hpp"
#include "spacevla/v1/anchor.pb.h"

namespace spacevla::loop {

inline constexpr double kDisturbance_m = 0.01;
inline constexpr double kDisturbance_rad = 0.1;

// DART (Laskey et al. 2017): the executed action = the actor's action + N(0, sigma) per translation
// and rotation component, clipped into the controller's per-step limits; the gripper is perturbed
// only by a false close (below). The noise stream is seeded from (seed, the episode's seed), so an
// episode's noise is reproducible. The step's label stays the clean action: the demonstrator's
// correction from the perturbed state.
//
// A false close, DART for the gripper: with false_close_probability per episode, once, before the
// grasp, the executed gripper is closed for false_close_steps steps from the first step at which the
// TCP is within a distance drawn uniformly from [false_close_min_m, false_close_max_m] of the grasp
// anchor's centre and the actor's own gripper is open. The labels stay the actor's: a re-planning
// expert's "open (in place), then on", so the data holds the state a policy's premature close
// leaves it in (closed on nothing, beside the part) and the way out of it, which clean
// demonstrations never show. Its draws use a stream of their own: the translation and rotation
// noise of an episode is the same with or without it.
struct ExecutionNoise {
  double translation_sigma_m = 0;
  double rotation_sigma_rad = 0;
  double false_close_probability = 0;
  int false_close_steps = 6;
  double false_close_min_m = 0.02;
  double false_close_max_m = 0.08;
  uint64_t seed = 0;
  // Perturb only what the controller executes as given: a perturbed motion that it would clamp,
  // joint-speed scale or re-anchor (CartesianController::preview) where the actor's clean one it
  // would not is executed clean instead (the false close still applies). Near the wrist's and
  // elbow's limits (the side grasps' tilt and turn, a carry at the reach) noise of a few hundredths
  // of a radian otherwise pushes a step the expert chose to be executable past them, and the
  // demonstration is lost (its labels would not be its motion); the draws stay the same either way.
  bool executable_only = false;
  bool enabled() const { return translation_sigma_m > 0 || rotation_sigma_rad > 0 || false_close_probability > 0; }
};

struct RunOptions {
  int max_steps = 300;                            // actions at most (30 s at 10 Hz: the task's limit)
  std::string instruction;                        // empty: kAnchorInstruction with a marker, kNoAnchorInstruction without
  std::string episode_id;                         // empty: "seed-<seed>"
  std::chrono::milliseconds act_deadline{2000};   // per act()
  std::chrono::milliseconds mark_deadline{2000};  // per marker call (AnchorClient deadlines; in process: none needed)
  ActionSource* labeller = nullptr;               // asked for a label at every step, NOT executed (DAgger relabelling:
                                                  // the actor is a policy, the labeller the expert); null: label = actor's clean action
  ExecutionNoise noise;
  bool keep_marker_scene = false;                 // true: the marker's scene stays on the server after the episode (the demo)
  // Called once after the reset and every begin(), before the first observation is marked (e.g. the
  // demo's XR authoring against the episode's start state).
  std::function<void(const sim_backend::Simulator&)> on_begin;
};

// One control step as on_step sees it (references valid during the call).
struct StepRecord {
  const sim_backend::SimObservation& obs;
  const cv::Mat3b& marked;                  // what the actor saw (obs RGB without a marker)
  const v1::RenderMasksResponse& masks;     // the anchor server's annotations (empty without a marker)
  policy::TaskStage stage;
  int step_index;
  policy::Action executed{};                // what is stepped (the actor's action, + noise)
  policy::Action label{};                   // the labeller's action, else the actor's clean one
  bool has_action = false;                  // false on the final observation (done or the step limit)
  const char* actor_phase = "";             // after act() (the expert's phase for this step)
  const char* labeller_phase = "";
  double mark_ms = 0;                       // this step's marking (0 without a marker)
  double act_ms = 0;                        // this step's act() (+ the labeller's)
};

// kTaskDone: the task monitor ended the episode (placed, or dropped); kTimeLimit: the task's own time
// limit ran out first (TaskEvents::timed_out); kStepLimit: RunOptions::max_steps did.
enum class EndReason { kTaskDone, kStepLimit, kActorError, kMarkError, kSimError, kTimeLimit };
// "task_done", "step_limit", "actor_error", "mark_error", "sim_error", "time_limit"
const char* to_string(EndReason reason);

struct EpisodeOutcome {
  sim_backend::TaskEvents events;  // at the last observation
  int steps = 0;                   // actions executed
  EndReason reason = EndReason::kStepLimit;
  std::string message;             // the error's text (empty for kTaskDone / kStepLimit / kTimeLimit)
  std::optional<policy::PolicyErrorCode> policy_error;  // kActorError from a policy::PolicyError: its code
  std::string last_phase;          // the actor's phase at the end
  bool disturbed_before_grasp = false;
  int clamped_steps = 0;         // actions the controller had to clamp
  int reanchored_steps = 0;      // steps whose target the controller re-anchored (out of reach)
  int speed_limited_steps = 0;   // steps whose joint motion the controller scaled down
  int noise_withheld_steps = 0;  // ExecutionNoise::executable_only: steps executed clean instead
  LabelMotionTracker label_motion;  // every executed action against the tcp motion that followed it
  int max_contacts = 0;          // most contacts in any observed state (the model's nconmax bounds it)
  int max_constraint_rows = 0;   // most constraint rows (njmax bounds them)

  bool failed() const { return reason == EndReason::kActorError || reason == EndReason::kMarkError ||
                               reason == EndReason::kSimError; }
  bool clean_success() const { return !failed() && events.place_success && !disturbed_before_grasp; }
  // Every action executed as given (none clamped, joint-speed scaled or re-anchored), so each is the
  // motion that followed it; the expert sends an unexecutable step only when no fraction of it is
  // executable (a goal past the reach), and collect re-draws such a demonstration.
  bool actions_executed_as_given() const {
    return clamped_steps == 0 && speed_limited_steps == 0 && reanchored_steps == 0;
  }
};

class EpisodeRunner {
 public:
  // Non-owning; both must outlive the runner. marker == nullptr: no anchors (frames unmarked, masks
  // empty: the no-anchor baseline).
  EpisodeRunner(sim_backend::Simulator& sim, AnchorMarker* marker);

  // reset(config) (want_depth forced on with a marker: the arm hides the marks behind it) ->
  // marker.begin -> actor.begin (labeller.begin) -> on_begin -> per step as above, until the task
  // monitor says done or max_steps actions. The marker's scene is ended at the end unless
  // keep_marker_scene.
  EpisodeOutcome run(const sim_backend::EpisodeConfig& config, ActionSource& actor, const RunOptions& options,
                     const std::function<void(const StepRecord&)>& on_step = {});

  sim_backend::Simulator& simulator() { return sim_; }
  AnchorMarker* marker() { return marker_; }

 private:
  sim_backend::Simulator& sim_;
  AnchorMarker* marker_;
  cv::Mat3b marked_;                // reused across steps
  v1::RenderMasksResponse masks_;   // reused across steps
};

// PRE_GRASP until the task monitor's (latched) grasp_done, then POST_GRASP: the one rule.
inline policy::TaskStage stage_of(const sim_backend::TaskEvents& events) {
  return events.grasp_done ? policy::TaskStage::kPostGrasp : policy::TaskStage::kPreGrasp;
}

}  // namespace spacevla::loop
