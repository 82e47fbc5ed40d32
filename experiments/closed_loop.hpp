// Closed-loop runs of a learned policy in the simulator through the episode runner (loop/): the
// measure that counts for a policy (offline action error says little about it, docs/DESIGN.md §8),
// and DAgger's data source.
//
//   run_closed_loop   N episodes (given seeds) with the policy acting on the marked frames; per
//                     episode the task events, distances and how it ended; workers in parallel, each
//                     with its own Simulator, anchor marker (in process, on one shared engine) and
//                     policy instance (stateful policies keep per-episode state); optionally a
//                     per-step trace with the expert's label for each state (trace_path).
//   collect_dagger    the same rollouts with the privileged expert as the LABELLER (re-planning from
//                     the measured state, never executed): every visited state becomes a training
//                     sample labelled with the expert's action (DAgger, Ross et al. 2011).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "collect.hpp"
#include "spacevla/loop/anchor_marker.hpp"
#include "spacevla/policy/policy.hpp"
#include "spacevla/sim_backend/simulator.hpp"
#include "spacevla/tinyvla/dataset.hpp"

namespace spacevla::experiments {

using PolicyFactory = std::function<std::unique_ptr<policy::Policy>()>;

struct ClosedLoopOptions {
  std::vector<uint64_t> seeds;  // one episode per seed (the Simulator's episode for it)
  sim_backend::CameraMotion camera = sim_backend::CameraMotion::kStatic;
  int width = 224, height = 224;
  int max_steps = 300;
  bool anchors = true;          // false: the no-anchor baseline (unmarked frames, its instruction)
  loop::MarkerOptions marker;
  std::string assets_dir = sim_backend::default_assets_dir();
  int workers = 1;
  // The re-planning expert's translation per step when it labels (DAgger, trace_path): the step of the
  // demonstrations the policy learnt from (their dataset's expert_step_m).
  double labeller_step_m = kDemonstrationStepM;
  // ... and how close it brings a carried object's footprint to the place point before lowering
  // (sim_backend::ExpertConfig::place_align_tol_m; the dataset's place_tolerance_m), so DAgger's
  // labels end a carry where the demonstrations did.
  double labeller_place_tolerance_m = sim_backend::ExpertConfig{}.place_align_tol_m;
  // The labeller's funnel (sim_backend::ExpertConfig::funnel): the approach follows from the state
  // (a cone around the way in, straight to the pre-grasp from above it), not from the phase the
  // labeller's own history left it in. false: the re-planning expert as collect's DART uses it.
  bool labeller_funnel = true;
  // run_closed_loop only. Non-empty: one JSON line per step into this file (what went wrong where):
  // the stage, the TCP's offset from the grasp-anchor centre (world, m), the gripper opening, the
  // executed action, and what the re-planning expert would have done in the same state (a labeller,
  // never executed) with its phase.
  std::string trace_path;
};

struct ClosedLoopEpisode {
  uint64_t seed = 0;
  std::string object, affordance;
  bool grasp_success = false;
  bool full_success = false;       // grasp + placement (the task's place_success)
  double grasp_distance_m = -1;    // executed grasp point to the grasp-anchor centre (-1: no grasp)
  double place_distance_m = -1;    // object centre after release to the place-anchor centre
  // Where the gripper went (docs/DESIGN.md §7's failure analysis): the TCP's closest approach to the
  // grasp-anchor centre before the grasp, and its distance from it when the gripper was first
  // commanded closed (-1: never).
  double closest_to_grasp_m = -1;
  double first_close_from_grasp_m = -1;
  int steps = 0;
  std::string end_reason;          // loop::to_string(EndReason)
  std::string message;
  double mean_act_ms = 0;
};

struct ClosedLoopSummary {
  std::vector<ClosedLoopEpisode> episodes;  // in seed order
  int full_successes() const;
  int grasp_successes() const;
  double success_rate() const;
};

// One episode's record as JSON (training.json's closed-loop checks, spacevla rollout --json).
nlohmann::json episode_json(const ClosedLoopEpisode& e);

// The expert as a labeller of the states a policy drove to (DAgger, trace_path): re-planning from the
// measured state, with the options' step, funnel and place tolerance.
sim_backend::ExpertConfig labelling_expert(const ClosedLoopOptions& options);

// What a dataset's manifest (dataset.json) tells its closed-loop runs: the held-out (val) seeds in
// manifest order, at most max_val_seeds; whether its frames are marked; and the expert it was
// recorded with, so DAgger labels the way the demonstrations move (collect's expert_step_m and
// place_tolerance_m, each at its default when absent).
struct DatasetLoopSettings {
  std::vector<uint64_t> val_seeds;
  bool anchors = true;
  double labeller_step_m = kDemonstrationStepM;
  double labeller_place_tolerance_m = sim_backend::ExpertConfig{}.place_align_tol_m;
};
DatasetLoopSettings loop_settings_from_manifest(const nlohmann::json& manifest, std::size_t max_val_seeds);

ClosedLoopSummary run_closed_loop(const PolicyFactory& make_policy, const ClosedLoopOptions& options,
                                  const std::function<void(const ClosedLoopEpisode&)>& on_episode = {});

struct DaggerOptions {
  ClosedLoopOptions rollout;  // seeds, camera, size, steps
  int image_size = 128;       // the frames are stored downsampled to the network's input
  bool depth = false;         // also each step's depth (a depth network's DAgger)
  tinyvla::FoveaLoad fovea;   // also each step's window around the TCP (a fovea network's DAgger)
};

// One DAgger round: the policy acts, the expert labels. Returns one EpisodeFrames per rollout (train
// split), named "dagger-<tag>-seed-<seed>", with `summary` (may be null) the rollouts' outcomes.
std::vector<tinyvla::EpisodeFrames> collect_dagger(const PolicyFactory& make_policy, const DaggerOptions& options,
                                                   const std::string& tag, ClosedLoopSummary* summary,
                                                   const std::function<void(const ClosedLoopEpisode&)>& on_episode = {});

}  // namespace spacevla::experiments
