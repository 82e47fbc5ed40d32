#include "spacevla/sim_backend/expert_rollout.hpp"

#include <algorithm>

namespace spacevla::sim_backend {

ExpertRolloutResult rollout_expert(Simulator& sim, const EpisodeConfig& config, const ExpertConfig& expert_config,
                                   int max_steps, const std::function<void(const ExpertStep&)>& on_step) {
  const SimObservation* obs = &sim.reset(config);
  const EpisodeInfo& episode = sim.episode();
  const ExpertGrasp grasp = expert_grasp_for(sim.model(), sim.indices(), episode.affordance);
  ScriptedExpert expert(sim.model(), sim.indices(), grasp, episode.anchors.p_world_place, expert_config);
  expert.set_controller(&sim.controller());  // actions the controller executes exactly: label == motion
  const Eigen::Isometry3d T_world_object0 = obs->T_world_object;
  ExpertRolloutResult result;
  for (;;) {
    if (obs->events.grasp_distance_m < 0) {  // the pads have not closed on the object yet
      const Eigen::Isometry3d delta = T_world_object0.inverse() * obs->T_world_object;
      if (delta.translation().norm() > kDisturbance_m || Eigen::AngleAxisd(delta.linear()).angle() > kDisturbance_rad) {
        result.disturbed_before_grasp = true;
      }
    }
    result.max_contacts = std::max(result.max_contacts, sim.data()->ncon);
    result.max_constraint_rows = std::max(result.max_constraint_rows, sim.data()->nefc);
    const bool last = obs->events.done || result.steps >= max_steps;
    ExpertStep step{*obs};
    if (!last) {
      step.action = expert.act(sim.data());
      step.has_action = true;
    }
    step.expert_phase = expert.phase_name();
    if (on_step) on_step(step);
    if (last) break;
    const Eigen::Isometry3d T_world_tcpBefore = obs->T_world_tcp;
    obs = &sim.step(step.action);
    result.label_motion.add(T_world_tcpBefore, step.action, obs->T_world_tcp);
    ++result.steps;
    result.clamped_steps += sim.last_step().clamped;
    result.reanchored_steps += sim.last_step().target_reanchored;
    result.speed_limited_steps += sim.last_step().speed_limited;
  }
  result.events = obs->events;
  result.last_phase = expert.phase_name();
  return result;
}

}  // namespace spacevla::sim_backend
