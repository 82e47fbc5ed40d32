#include "spacevla/loop/episode_runner.hpp"

#include <algorithm>
#include <exception>
#include <optional>
#include <random>

namespace spacevla::loop {

namespace sb = spacevla::sim_backend;
using Clock = std::chrono::steady_clock;

const char* to_string(EndReason reason) {
  switch (reason) {
    case EndReason::kTaskDone: return "task_done";
    case EndReason::kStepLimit: return "step_limit";
    case EndReason::kActorError: return "actor_error";
    case EndReason::kMarkError: return "mark_error";
    case EndReason::kSimError: return "sim_error";
    case EndReason::kTimeLimit: return "time_limit";
  }
  return "?";
}

namespace {

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// The executed action under DART noise: translation and rotation components perturbed, each kept
// within the controller's per-step clamp (so the noise itself never makes a step clamped); and the
// episode's false close, if it draws one.
class NoiseStream {
 public:
  NoiseStream(const ExecutionNoise& noise, uint64_t episode_seed, const sb::CartesianControllerConfig& limits)
      : noise_(noise), limits_(limits) {
    seed(rng_, noise.seed, episode_seed, 0xDA27u);
    if (noise.false_close_probability > 0) {
      std::mt19937_64 close_rng;
      seed(close_rng, noise.seed, episode_seed, 0xFC105Eu);
      std::uniform_real_distribution<double> u(0.0, 1.0);
      false_close_left_ = u(close_rng) < noise.false_close_probability ? noise.false_close_steps : 0;
      false_close_within_m_ = noise.false_close_min_m + u(close_rng) * (noise.false_close_max_m - noise.false_close_min_m);
    }
  }
  // to_grasp_m: the TCP's distance from the grasp anchor's centre; pre_grasp: before the grasp.
  policy::Action apply(const policy::Action& clean, double to_grasp_m, bool pre_grasp) {
    policy::Action a = clean;
    for (int i = 0; i < 6; ++i) {
      const bool translation = i < 3;
      const double sigma = translation ? noise_.translation_sigma_m : noise_.rotation_sigma_rad;
      const double limit = translation ? limits_.max_translation_m : limits_.max_rotation_rad;
      if (sigma > 0) a[i] = std::clamp(a[i] + sigma * normal_(rng_), -limit, limit);
    }
    // Once started (near the part, the actor's gripper open), the false close runs its steps whatever
    // the actor says: it is what a policy that closed there would do.
    const bool may_start =
        pre_grasp && policy::gripper_commands_open(clean[policy::kGripper]) && to_grasp_m <= false_close_within_m_;
    if (false_close_left_ > 0 && (closing_ || may_start)) {
      closing_ = true;
      --false_close_left_;
      a[policy::kGripper] = policy::kGripperClosed;
    }
    return a;
  }

 private:
  // One stream per (noise seed, episode seed, tag): the tag keeps the streams apart.
  static void seed(std::mt19937_64& rng, uint64_t noise_seed, uint64_t episode_seed, uint32_t tag) {
    std::seed_seq seq{static_cast<uint32_t>(noise_seed), static_cast<uint32_t>(noise_seed >> 32),
                      static_cast<uint32_t>(episode_seed), static_cast<uint32_t>(episode_seed >> 32), tag};
    rng.seed(seq);
  }
  ExecutionNoise noise_;
  sb::CartesianControllerConfig limits_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  int false_close_left_ = 0;          // executed-closed steps still to come (0: none this episode)
  double false_close_within_m_ = 0;   // this episode's trigger distance
  bool closing_ = false;
};

std::string error_text(const std::exception_ptr& e) {
  try {
    std::rethrow_exception(e);
  } catch (const std::exception& x) {
    return x.what();
  } catch (...) {
    return "unknown exception";
  }
}

}  // namespace

EpisodeRunner::EpisodeRunner(sb::Simulator& sim, AnchorMarker* marker) : sim_(sim), marker_(marker) {}

EpisodeOutcome EpisodeRunner::run(const sb::EpisodeConfig& config, ActionSource& actor, const RunOptions& options,
                                  const std::function<void(const StepRecord&)>& on_step) {
  EpisodeOutcome out;
  auto fail = [&out](EndReason reason, std::string message) {
    out.reason = reason;
    out.message = std::move(message);
  };
  sb::EpisodeConfig episode_config = config;
  if (marker_ != nullptr) episode_config.want_depth = true;  // the arm hides the marks behind it
  // A config the Simulator rejects is the caller's input, not an episode's failure: its
  // std::invalid_argument (naming the field) propagates.
  const sb::SimObservation* obs = &sim_.reset(episode_config);

  // The marker's scene lives from its begin() to the end of this call, whatever ends the episode.
  struct SceneGuard {
    AnchorMarker* marker = nullptr;
    ~SceneGuard() {
      if (marker == nullptr) return;
      try {
        marker->end();
      } catch (...) {  // the server is gone: nothing left to clean up there
      }
    }
  } guard;
  if (marker_ != nullptr) {
    marker_->set_call_deadline(options.mark_deadline);
    try {
      marker_->begin(sim_.episode(), sim_);
      if (!options.keep_marker_scene) guard.marker = marker_;
    } catch (const std::exception& e) {
      guard.marker = marker_;  // a half-made scene goes too
      fail(EndReason::kMarkError, std::string("marker begin: ") + e.what());
      return out;
    }
  }
  try {
    actor.begin(sim_);
  } catch (const std::exception& e) {
    fail(EndReason::kActorError, actor.name() + " begin: " + e.what());
    return out;
  }
  if (options.labeller != nullptr) {
    try {
      options.labeller->begin(sim_);
    } catch (const std::exception& e) {
      fail(EndReason::kActorError, "labeller " + options.labeller->name() + " begin: " + e.what());
      return out;
    }
  }
  if (options.on_begin) options.on_begin(sim_);

  const std::string instruction = !options.instruction.empty() ? options.instruction
                                  : marker_ != nullptr        ? kAnchorInstruction
                                                              : kNoAnchorInstruction;
  const std::string episode_id =
      options.episode_id.empty() ? "seed-" + std::to_string(sim_.episode().seed) : options.episode_id;
  std::optional<NoiseStream> noise;
  if (options.noise.enabled()) noise.emplace(options.noise, sim_.episode().seed, sim_.controller().config());

  const Eigen::Isometry3d T_world_object0 = obs->T_world_object;
  policy::TaskStage stage = policy::TaskStage::kPreGrasp;
  masks_.Clear();
  for (;;) {
    if (obs->events.grasp_distance_m < 0) {  // the pads have not closed on the object yet
      const Eigen::Isometry3d delta = T_world_object0.inverse() * obs->T_world_object;
      if (delta.translation().norm() > kDisturbance_m || Eigen::AngleAxisd(delta.linear()).angle() > kDisturbance_rad) {
        out.disturbed_before_grasp = true;
      }
    }
    out.max_contacts = std::max(out.max_contacts, sim_.data()->ncon);
    out.max_constraint_rows = std::max(out.max_constraint_rows, sim_.data()->nefc);
    if (stage_of(obs->events) == policy::TaskStage::kPostGrasp) stage = policy::TaskStage::kPostGrasp;  // latched
    const bool last = obs->events.done || out.steps >= options.max_steps;

    // mark
    double mark_ms = 0;
    if (marker_ != nullptr) {
      const auto t0 = Clock::now();
      try {
        marker_->mark(*obs, stage, &marked_, &masks_);
      } catch (const std::exception& e) {
        fail(EndReason::kMarkError, "mark (step " + std::to_string(obs->step_index) + "): " + e.what());
        break;
      }
      mark_ms = ms_since(t0);
    } else {
      marked_ = obs->frame.rgb;  // a header: the policy sees the rendered frame itself
    }

    // act (and label)
    StepRecord record{*obs, marked_, masks_, stage, obs->step_index};
    if (!last) {
      const auto t0 = Clock::now();
      auto ask = [&](ActionSource& source, const char* role, policy::Action* action) {
        const StepContext ctx{sim_, *obs, marked_, stage, instruction, episode_id, obs->step_index,
                              Clock::now() + options.act_deadline};
        try {
          *action = source.act(ctx);
        } catch (const policy::PolicyError& e) {
          out.policy_error = e.code();
          fail(EndReason::kActorError, std::string(role) + source.name() + " at step " +
                                           std::to_string(obs->step_index) + ": " + e.what());
          return false;
        } catch (...) {
          fail(EndReason::kActorError, std::string(role) + source.name() + " at step " +
                                           std::to_string(obs->step_index) + ": " + error_text(std::current_exception()));
          return false;
        }
        const std::string bad = policy::action_error(*action);
        if (!bad.empty()) {
          fail(EndReason::kActorError,
               std::string(role) + source.name() + " at step " + std::to_string(obs->step_index) + ": " + bad);
          return false;
        }
        return true;
      };
      policy::Action clean{};
      if (!ask(actor, "", &clean)) break;
      record.actor_phase = actor.phase();
      record.label = clean;
      if (options.labeller != nullptr) {
        if (!ask(*options.labeller, "labeller ", &record.label)) break;
        record.labeller_phase = options.labeller->phase();
      }
      if (noise) {
        const Eigen::Vector3d p_world_grasp = obs->T_world_object * sim_.episode().anchors.p_object_grasp;
        record.executed = noise->apply(clean, (obs->T_world_tcp.translation() - p_world_grasp).norm(),
                                       stage == policy::TaskStage::kPreGrasp);
        if (options.noise.executable_only) {
          auto as_given = [&](const policy::Action& a) {
            return sim_.controller().preview(a.data(), a.size()).executed_as_given();
          };
          if (!as_given(record.executed) && as_given(clean)) {
            std::copy(clean.begin(), clean.begin() + policy::kGripper, record.executed.begin());
            ++out.noise_withheld_steps;
          }
        }
      } else {
        record.executed = clean;
      }
      record.has_action = true;
      record.act_ms = ms_since(t0);
    } else {
      record.actor_phase = actor.phase();
      if (options.labeller != nullptr) record.labeller_phase = options.labeller->phase();
    }
    record.mark_ms = mark_ms;
    if (on_step) on_step(record);
    if (last) {
      // A timed-out episode is "done" to the task monitor, but it is not a finished task.
      out.reason = !obs->events.done       ? EndReason::kStepLimit
                   : obs->events.timed_out ? EndReason::kTimeLimit
                                           : EndReason::kTaskDone;
      break;
    }

    // step
    const Eigen::Isometry3d T_world_tcpBefore = obs->T_world_tcp;
    try {
      obs = &sim_.step(record.executed);
    } catch (const std::exception& e) {
      fail(EndReason::kSimError, "step " + std::to_string(record.step_index) + ": " + e.what());
      break;
    }
    out.label_motion.add(T_world_tcpBefore, record.executed, obs->T_world_tcp);
    ++out.steps;
    out.clamped_steps += sim_.last_step().clamped;
    out.reanchored_steps += sim_.last_step().target_reanchored;
    out.speed_limited_steps += sim_.last_step().speed_limited;
  }
  out.events = obs->events;
  out.last_phase = actor.phase();
  return out;
}

}  // namespace spacevla::loop
