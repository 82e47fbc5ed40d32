#include "spacevla/loop/action_source.hpp"

#include <stdexcept>

namespace spacevla::loop {

namespace sb = spacevla::sim_backend;

void ExpertSource::begin(const sb::Simulator& sim) {
  const sb::EpisodeInfo& episode = sim.episode();
  const sb::ExpertGrasp grasp = sb::expert_grasp_for(sim.model(), sim.indices(), episode.affordance);
  expert_.emplace(sim.model(), sim.indices(), grasp, episode.anchors.p_world_place, config_);
  // Actions the controller executes exactly: each recorded action is the motion that followed it.
  expert_->set_controller(&sim.controller());
}

policy::Action ExpertSource::act(const StepContext& ctx) {
  if (!expert_) throw std::logic_error("ExpertSource::act before begin");
  return expert_->act(ctx.sim.data());
}

policy::Action PolicySource::act(const StepContext& ctx) {
  input_.rgb_marked = ctx.marked;  // a header copy: the runner keeps the pixels alive for the call
  if (options_.send_depth || policy_.wants_depth()) {
    input_.depth_m = ctx.obs.frame.depth_m;
  } else {
    input_.depth_m.release();
  }
  if (options_.send_robot_state) {
    if (!input_.robot) input_.robot.emplace();
    input_.robot->T_world_tcp = ctx.obs.T_world_tcp;
    input_.robot->gripper_opening = ctx.obs.gripper_opening;
    input_.robot->joint_positions_rad.assign(ctx.obs.joint_positions_rad.begin(), ctx.obs.joint_positions_rad.end());
  } else {
    input_.robot.reset();
  }
  input_.instruction = ctx.instruction;
  input_.stage = ctx.stage;
  input_.unnorm_key = options_.unnorm_key;
  input_.episode_id = ctx.episode_id;
  input_.step_index = ctx.step_index;
  const policy::PolicyOutput out = policy_.predict(input_, ctx.deadline);
  last_inference_ms_ = out.inference_ms;
  return out.action;
}

}  // namespace spacevla::loop
