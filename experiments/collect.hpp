// `spacevla collect`: expert demonstrations in the paper's dataset layout (docs/DESIGN.md §6).
//
// For each episode index i in [0, N): the Simulator's randomized episode for seed base + i (object,
// pose, grasp affordance, place spot; camera mode drawn from the seed unless fixed), run by the
// scripted expert with its anchors on an anchor server, through loop/'s EpisodeRunner (AnchorMarker:
// masks re-projected every step, the grasp anchor retired at the grasp event). A failed demonstration (the task rules' full-task
// failure, the object pushed before the grasp: EpisodeOutcome::clean_success, or an action the controller
// could not execute as given: EpisodeOutcome::actions_executed_as_given) is re-drawn with the next
// attempt's seed (base + i + attempt * 2^32), up to max_attempts; so episode i is deterministic for a
// base seed, whatever the worker count or how often the job was interrupted. With a grasp filter
// (CollectOptions::grasp) the seeds are those of the asked kind, in the same order.
//
// Layout under out_dir:
//   collect_config.json            the options that shape the data (a resume must match them) and
//                                  created_utc, the dataset's creation time
//   episode_XXXX_<created_utc>/    one per episode, complete or absent: written to
//                                  .episode_XXXX.partial/, synced, then renamed. Named by the
//                                  dataset's creation time, so that a resumed dataset is byte for byte
//                                  the uninterrupted one (every file, the manifest's names included)
//     frames/raw/NNNN.png          the rendered RGB observation of step NNNN
//     frames/marked/NNNN.png       the same with the anchor masks composited (what the VLA sees)
//     frames/depth/NNNN.png        with --depth: the rendered depth, 16-bit PNG in millimetres
//                                  along the optical axis, 0 = no surface
//     trajectory.jsonl             per observation: time, joints, tcp pose, gripper opening, the
//                                  action taken from it (null on the last; the expert's clean label),
//                                  gripper command, task stage, expert phase, object pose, task
//                                  events; with DART noise also executed_action (what was stepped)
//     annotations.json             the anchors as stored (object-relative poses, radii; ids derived
//                                  from the seed), their parents' poses (scene_objects: the table,
//                                  the object at its initial pose) and per frame the camera (pose,
//                                  intrinsics, distortion) and each drawn anchor's image-space mask
//                                  (centre, box, pixels, visible fraction, occlusion)
//     metadata.json                object, affordance, seeds, camera, image size, mask mode, outcome,
//                                  what the controller did with the actions
//     openvla_train.jsonl          per action: {"image", "instruction", "action"} (image relative to
//                                  the episode directory)
//   dataset.json                   the manifest: every episode's directory, split, outcome, frames;
//                                  the camera mix; label_motion (each action against the tcp motion
//                                  that followed it, from the trajectories) and the fraction of
//                                  training actions outside q01..q99 per dimension
//   openvla_train.jsonl, openvla_val.jsonl
//                                  the episode files concatenated by split (images relative to out_dir)
//   dataset_statistics.json        OpenVLA action and proprio statistics from the TRAINING split only,
//                                  under the dataset's key (dataset_name, + "_no_anchors" for the
//                                  baseline)
//   preview.png                    the first 24 episodes at a glance (a marked frame a third in)
// The split is by episode: a seeded permutation of the indices, the first round(N * train_fraction)
// train (120 / 80 for 200). Episodes whose every attempt failed are kept (outcome recorded) but left
// out of both jsonl files and the statistics.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "spacevla/sim_backend/expert.hpp"

namespace spacevla::experiments {

// The expert's translation per step (each component, m) in recorded demonstrations: ~146 frames per
// episode (the paper: ~150). Whatever labels a policy's states later (DAgger, rollout --trace) must use
// the step of the data the policy learnt from: the expert's own default (ExpertConfig, 4 cm) is ~6x
// the demonstrations' q99 and would be clipped by BOUNDS_Q99 normalisation, direction distorted.
inline constexpr double kDemonstrationStepM = 0.007;

struct CollectOptions {
  std::string out_dir = "out/dataset";
  std::string assets_dir;              // defaults to the source tree's assets/
  int episodes = 200;
  uint64_t seed = 0;                   // base seed
  int workers = 2;                     // parallel episodes (threads, one Simulator each)
  int width = 224;
  int height = 224;
  std::string camera = "random";       // random (static / jitter / orbit from the seed) | static | jitter | orbit
  std::string mode = "decal";          // mask mode: decal | disk | fixed
  bool anchors = true;                 // false: the no-anchor baseline (unmarked frames, its instruction)
  double train_fraction = 0.6;
  int max_steps = 300;                 // 30 s at 10 Hz: the task's time limit
  int max_attempts = 3;
  double expert_step_m = kDemonstrationStepM;
  // DART: Gaussian noise added to the executed actions' translation (m) and rotation (rad) components
  // (seeded per episode from the base seed and the episode's seed; the gripper is perturbed only by
  // dart_false_close). The recorded action stays the expert's clean one: its correction from the
  // perturbed state. 0: off.
  double dart_sigma_m = 0;
  double dart_sigma_rad = 0;
  // DART for the gripper (loop::ExecutionNoise's false close): the probability per episode of one
  // premature close, executed near the part before the grasp while the labels stay the expert's
  // (reopen, then on). 0: off. Recorded in collect_config.json only when on.
  double dart_false_close = 0;
  // DART: perturb only motions the controller executes as given (loop::ExecutionNoise::
  // executable_only): where the noise would push a step past a joint limit or a singularity, that
  // step is executed clean. Recorded in collect_config.json only when on.
  bool dart_executable_only = false;
  // DART's re-planning expert, the last place_align_m of a placement: it descends only with the
  // object's footprint centre this close to the place point (ExpertConfig::place_align_tol_m).
  double place_tolerance_m = sim_backend::ExpertConfig{}.place_align_tol_m;
  // Also write each step's rendered depth (frames/depth/NNNN.png, image_io.hpp's 16-bit millimetres):
  // what a depth-using policy (tinyvla --depth) trains on. Recorded in collect_config.json only when on.
  bool depth = false;
  // Only episodes whose seed draws a grasp of this kind: "any" (every seed), "side" (the gripper comes
  // in from the side: projection::GraspAffordance::from_the_side) or "top" (every other). Episode i is
  // then the i-th such seed from the base (its retries: the next such seeds of its attempt strides),
  // so the layouts are the Simulator's own draws, just fewer kinds of them. Recorded in
  // collect_config.json only when not "any".
  std::string grasp = "any";
  std::string server;                  // host:port of a running anchor server; empty = start one in-process
  std::string token;
  std::string dataset_name = "spacevla_tabletop";
  bool progress = true;
};

// How often an episode's grasp intent reaches the policy's image before the grasp (the frames where
// the scene is PRE_GRASP): shown in any form (visible or ghosted pixels drawn) and directly visible
// (at least half of the mark's footprint seen directly: visible_fraction >= 0.5).
struct IntentCounts {
  long pre_grasp_frames = 0;
  long shown_frames = 0;
  long visible_frames = 0;
  int episodes = 0;
  int episodes_never_visible = 0;
};

struct CollectSummary {
  int episodes = 0;                 // total in the dataset
  int collected = 0;                // by this run
  int resumed = 0;                  // already complete on disk
  int attempts = 0;                 // by this run, including failed demonstrations
  int first_attempt_successes = 0;  // by this run
  int failed_episodes = 0;          // in the dataset: every attempt failed
  long frames = 0;                  // in the dataset
  double wall_s = 0;
  std::map<std::string, IntentCounts> intent;  // "object/affordance" -> counts over the dataset's episodes
};

// Throws std::invalid_argument for bad options (naming the option) and std::runtime_error when
// out_dir holds a dataset collected with different options.
CollectSummary run_collect(const CollectOptions& options);

// The training episodes: indices of the first round(n * train_fraction) of a seeded permutation,
// ascending.
std::vector<int> train_episode_indices(int n, double train_fraction, uint64_t seed);
uint64_t episode_seed(uint64_t base_seed, int index, int attempt);
// Whether the Simulator's episode for `seed` (plan_episode: the object and affordance it draws) has a
// grasp of `kind` ("any", "side", "top"); throws std::invalid_argument for another kind.
bool seed_draws_grasp(uint64_t seed, const std::string& kind, const std::string& assets_dir);
std::string episode_prefix(int index);  // "episode_0007"

}  // namespace spacevla::experiments
