// Where an episode's actions come from. The episode runner (episode_runner.hpp) asks an ActionSource
// for one action per control step, AFTER the step's observation has been marked, so a policy acts on
// exactly the frame it is shown: the privileged scripted expert (ExpertSource, reads the true MuJoCo
// state) and any policy::Policy — a backend in process or a RemotePolicy over gRPC (PolicySource) —
// are interchangeable actors (collect, the demo, DAgger, eval), and a second source can label the
// steps another one executes (DAgger's relabelling).
#pragma once

#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "spacevla/policy/policy.hpp"
#include "spacevla/sim_backend/expert.hpp"
#include "spacevla/sim_backend/simulator.hpp"

namespace spacevla::loop {

// Everything an action source may look at for one control step (valid for the act() call only).
struct StepContext {
  const sim_backend::Simulator& sim;       // privileged: only the expert reads sim.data()
  const sim_backend::SimObservation& obs;
  const cv::Mat3b& marked;                 // the frame a policy sees (== obs RGB when unmarked)
  policy::TaskStage stage;
  const std::string& instruction;
  std::string episode_id;                  // e.g. "seed-<seed>"; goes to PolicyInput::episode_id
  int step_index;                          // 0 right after reset; PolicyInput::step_index
  policy::Clock::time_point deadline;      // for this act()
};

class ActionSource {
 public:
  virtual ~ActionSource() = default;
  // After each reset (and the marker's begin), before the first act().
  virtual void begin(const sim_backend::Simulator& sim) {}
  // The action for ctx.obs. Throws on failure (policy::PolicyError, ...); the runner ends the
  // episode with EndReason::kActorError and the exception's text.
  virtual policy::Action act(const StepContext& ctx) = 0;
  virtual std::string name() const = 0;
  virtual const char* phase() const { return ""; }  // the expert's phase name, "" otherwise
};

// The privileged scripted expert (sim_backend/expert.hpp). begin() builds a fresh ScriptedExpert for
// the episode (its grasp from the episode's affordance, its place point the place anchor, the config
// given here) and hands it the Simulator's controller, so every action it returns is one the
// controller executes as given. Deterministic; ignores the deadline (in process, bounded work: a
// side grasp's rehearsal at the first act() can take a few seconds of CPU).
class ExpertSource final : public ActionSource {
 public:
  explicit ExpertSource(sim_backend::ExpertConfig config = {}) : config_(config) {}
  void begin(const sim_backend::Simulator& sim) override;
  // Throws std::logic_error before begin().
  policy::Action act(const StepContext& ctx) override;
  std::string name() const override { return "expert"; }
  const char* phase() const override { return expert_ ? expert_->phase_name() : ""; }
  const sim_backend::ExpertConfig& config() const { return config_; }

 private:
  sim_backend::ExpertConfig config_;
  std::optional<sim_backend::ScriptedExpert> expert_;
};

struct PolicySourceOptions {
  bool send_depth = false;        // the observation's depth (when rendered) goes with the input; always
                                  // when the policy wants_depth()
  bool send_robot_state = true;   // the measured tcp pose, gripper opening and joints
  std::string unnorm_key;         // PolicyInput::unnorm_key (empty: the policy's default)
};

// A policy::Policy as an actor: builds its PolicyInput from the step (rgb_marked = the marked frame,
// the robot state measured in the observation, instruction, stage, episode id and step index) and
// calls predict(input, ctx.deadline); a RemotePolicy passes the deadline on to its gRPC call. The
// policy must outlive the source. The input is reused across steps (no per-step allocation once the
// first step has sized it).
class PolicySource final : public ActionSource {
 public:
  explicit PolicySource(policy::Policy& policy, PolicySourceOptions options = {})
      : policy_(policy), options_(std::move(options)) {}
  policy::Action act(const StepContext& ctx) override;
  std::string name() const override { return "policy " + policy_.name(); }
  // The backend's own time for the last prediction (PolicyOutput::inference_ms).
  double last_inference_ms() const { return last_inference_ms_; }

 private:
  policy::Policy& policy_;
  PolicySourceOptions options_;
  policy::PolicyInput input_;
  double last_inference_ms_ = 0;
};

}  // namespace spacevla::loop
