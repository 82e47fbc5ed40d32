// spacevla: the project's command-line tool. Subcommands: demo (the main job), anchors (manage anchors
// on a running server), collect (expert demonstrations). Later issues add train, eval and report.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "spacevla/loop/anchor_client.hpp"
#include "spacevla/loop/episode_runner.hpp"
#include "anchors_cli.hpp"
#include "collect.hpp"
#include "demo.hpp"
#include "closed_loop.hpp"
#include "spacevla/tinyvla/tinyvla_policy.hpp"
#include "train.hpp"

int main(int argc, char** argv) {
  using namespace spacevla::experiments;
  CLI::App app{"SpaceVLA: 3D grasp/place anchors re-projected into the images a VLA policy sees."};
  app.require_subcommand(1);

  DemoOptions demo;
  demo.assets_dir = SPACEVLA_ASSETS_DIR;
  std::vector<int> size{demo.width, demo.height};
  bool demo_quiet = false;
  CLI::App* demo_cmd = app.add_subcommand(
      "demo",
      "one MuJoCo pick-and-place by the scripted expert under an orbiting camera, its grasp (green) and place "
      "(blue) anchors re-projected by the anchor server into every frame; the grasp anchor, authored by ray-cast "
      "and checked against the episode's, is retired at the grasp. The anchors are authored in XR on the simulated "
      "headset, which shows the scene. Writes to --out: frame_XXX.png, demo.avi (MJPG, 10 fps), contact_sheet.png, "
      "headset_grasp_select.png and headset_place_select.png (what the headset showed at the two selects), "
      "summary.json. Exits 3 if the expert fails the task");
  demo_cmd->add_option("--out", demo.out_dir, "output folder")->capture_default_str();
  demo_cmd->add_option("--size", size, "image width height, pixels")->expected(2)->capture_default_str();
  demo_cmd->add_option("--mode", demo.mode, "mask mode: decal (occlusion-aware), disk, or fixed (the paper's baseline)")
      ->check(CLI::IsMember({"decal", "disk", "fixed"}))
      ->capture_default_str();
  demo_cmd->add_option("--camera", demo.camera, "camera: orbit (circles the table), jitter (hand-held), static")
      ->check(CLI::IsMember({"orbit", "jitter", "static"}))
      ->capture_default_str();
  demo_cmd->add_option("--seed", demo.seed, "episode seed (object pose, place spot)")->capture_default_str();
  demo_cmd->add_option("--object", demo.object, "object: mug, pot, thermos, saucepan; empty = from the seed")
      ->capture_default_str();
  demo_cmd->add_option("--affordance", demo.affordance, "grasp affordance of the object (assets/objects.json); "
                       "empty = from the seed")->capture_default_str();
  demo_cmd->add_option("--max-steps", demo.max_steps, "control steps at most (10 Hz); the expert must finish within")
      ->capture_default_str();
  demo_cmd->add_option("--expert-step", demo.expert_step_m, "expert translation per step, metres")
      ->capture_default_str();
  demo_cmd->add_option("--tiles", demo.tiles, "contact-sheet tiles across the episode")->capture_default_str();
  demo_cmd->add_option("--sheet-steps", demo.sheet_steps,
                       "the contact sheet shows these steps (e.g. 20,60,90) instead of --tiles spread over the episode")
      ->delimiter(',');
  demo_cmd->add_option("--alpha", demo.alpha, "anchor colour blend weight in (0, 1]")->capture_default_str();
  demo_cmd->add_option("--hidden", demo.hidden,
                       "hidden part of an anchor (behind the arm, the object...): ghost (hatched + outlined), hide, or "
                       "solid (the paper's always-drawn marks)")
      ->capture_default_str();
  demo_cmd->add_option("--server", demo.server, "use a running anchor server (host:port) instead of starting one");
  demo_cmd->add_option("--token", demo.token, "bearer token for --server")->envname("SPACEVLA_TOKEN");
  demo_cmd->add_option("--assets", demo.assets_dir, "asset folder")->capture_default_str();
  demo_cmd->add_flag("--quiet", demo_quiet, "no per-step lines");
  demo_cmd->callback([&] {
    demo.width = size[0];
    demo.height = size[1];
    demo.quiet = demo_quiet;
    if (const int rc = run_demo(demo); rc != 0) throw CLI::RuntimeError(rc);  // message already on stderr
  });

  add_anchors_command(app);

  CollectOptions collect;
  collect.assets_dir = SPACEVLA_ASSETS_DIR;
  std::vector<int> collect_size{collect.width, collect.height};
  bool no_anchors = false, quiet = false;
  CLI::App* collect_cmd = app.add_subcommand(
      "collect",
      "expert pick-and-place demonstrations in the paper's layout: episode_XXXX_<time>/ (raw and anchor-marked frames, "
      "trajectory, anchor annotations, metadata, openvla_train.jsonl), a train/val split by episode, OpenVLA "
      "dataset_statistics.json (action and proprio) and dataset.json (manifest, label-vs-motion figures); resumes an "
      "interrupted run in the same --out, byte for byte");
  collect_cmd->add_option("--out", collect.out_dir, "dataset folder (created; an existing one is resumed)")
      ->capture_default_str();
  collect_cmd->add_option("--episodes", collect.episodes, "number of episodes")->capture_default_str();
  collect_cmd->add_option("--seed", collect.seed, "base seed: episode i uses seed + i")->capture_default_str();
  collect_cmd->add_option("--workers", collect.workers, "episodes recorded in parallel (one simulator each)")
      ->capture_default_str();
  collect_cmd->add_option("--size", collect_size, "image width height, pixels")->expected(2)->capture_default_str();
  collect_cmd->add_option("--camera", collect.camera, "camera: random (static, jitter or orbit drawn per episode from its seed, about a third each), static (the "
                          "paper's fixed workspace camera, the same for every frame of every episode), jitter, orbit")
      ->check(CLI::IsMember({"random", "static", "jitter", "orbit"}))
      ->capture_default_str();
  collect_cmd->add_option("--mode", collect.mode, "mask mode: decal (occlusion-aware), disk, or fixed (the paper's)")
      ->check(CLI::IsMember({"decal", "disk", "fixed"}))
      ->capture_default_str();
  collect_cmd->add_flag("--no-anchors", no_anchors, "the no-anchor baseline: unmarked frames, its instruction, its own statistics key "
                        "(<name>_no_anchors); no anchor server or client");
  collect_cmd->add_option("--train-fraction", collect.train_fraction, "episodes in the training split (0.6: 120 of 200)")
      ->capture_default_str();
  collect_cmd->add_option("--max-steps", collect.max_steps, "control steps per episode (10 Hz)")->capture_default_str();
  collect_cmd->add_option("--attempts", collect.max_attempts, "tries (new seeds) for an episode whose demonstration fails")
      ->capture_default_str();
  collect_cmd->add_option("--expert-step", collect.expert_step_m, "expert translation per step, metres")
      ->capture_default_str();
  collect_cmd->add_option("--dart-sigma-m", collect.dart_sigma_m,
                          "DART: std. deviation of the noise added to each executed translation component, metres "
                          "(the recorded action stays the expert's clean label; 0: off)")
      ->capture_default_str();
  collect_cmd->add_option("--dart-sigma-rad", collect.dart_sigma_rad,
                          "DART: std. deviation of the noise added to each executed rotation component, radians")
      ->capture_default_str();
  const std::string false_close_help = [] {
    const spacevla::loop::ExecutionNoise n;
    char text[400];
    std::snprintf(text, sizeof text,
                  "DART for the gripper: probability per episode of one premature close, executed %g-%g cm from "
                  "the grasp anchor before the grasp for %d steps while the recorded labels stay the expert's "
                  "(reopen in place, then on): the state a policy's early close leaves it in, and the way out "
                  "(0: off)",
                  100 * n.false_close_min_m, 100 * n.false_close_max_m, n.false_close_steps);
    return std::string(text);
  }();
  collect_cmd->add_option("--dart-false-close", collect.dart_false_close, false_close_help)->capture_default_str();
  collect_cmd->add_flag("--dart-executable-only", collect.dart_executable_only,
                        "DART: perturb only motions the controller executes as given; where the noise would push a "
                        "step past a joint limit or singularity (the side grasps' tilt and turn) that step runs clean, "
                        "instead of the demonstration being re-drawn because its labels are not its motion");
  collect_cmd->add_option("--place-tolerance", collect.place_tolerance_m,
                          "DART: in the last 2 cm of a placement the re-planning expert descends only with the object's "
                          "footprint centre this close to the place point, metres (at most 0.01, its touch-down retry "
                          "distance). Under noise the default makes a tall object hanging from its top shuffle sideways "
                          "there instead of descending")
      ->capture_default_str();
  collect_cmd->add_option("--grasp", collect.grasp,
                          "only episodes whose seed draws this kind of grasp: any, side (the gripper comes in from the "
                          "side: mug and pot handles, thermos body) or top (rims, the cap, the saucepan's handle); "
                          "episode i is then the i-th such seed from --seed")
      ->check(CLI::IsMember({"any", "side", "top"}))
      ->capture_default_str();
  collect_cmd->add_flag("--depth", collect.depth,
                        "also write each step's depth (frames/depth/NNNN.png: 16-bit PNG, millimetres along the "
                        "optical axis, 0 = no surface), for a policy trained with depth (train --depth)");
  collect_cmd->add_option("--server", collect.server, "use a running anchor server (host:port) instead of starting one");
  collect_cmd->add_option("--token", collect.token, "bearer token for --server")->envname("SPACEVLA_TOKEN");
  collect_cmd->add_option("--assets", collect.assets_dir, "asset folder")->capture_default_str();
  collect_cmd->add_flag("--quiet", quiet, "no progress bar");
  collect_cmd->callback([&] {
    collect.width = collect_size[0];
    collect.height = collect_size[1];
    collect.anchors = !no_anchors;
    collect.progress = !quiet;
    const CollectSummary s = run_collect(collect);
    std::printf("collected %d episode(s) (%d resumed) into %s: %ld frames, %d attempt(s), first-attempt expert success "
                "%d/%d, %d episode(s) excluded (every attempt failed); %.1f s, %.2f episodes/min\n",
                s.collected, s.resumed, collect.out_dir.c_str(), s.frames, s.attempts, s.first_attempt_successes,
                s.collected, s.failed_episodes, s.wall_s, s.wall_s > 0 ? 60.0 * s.collected / s.wall_s : 0.0);
    if (!s.intent.empty()) std::printf("grasp intent in the pre-grasp frames (shown in any form / directly visible):\n");
    for (const auto& [affordance, c] : s.intent) {
      std::printf("  %-18s %6.1f %% / %5.1f %%  of %ld frames, %d episode(s), %d never directly visible\n",
                  affordance.c_str(), 100.0 * c.shown_frames / std::max(1L, c.pre_grasp_frames),
                  100.0 * c.visible_frames / std::max(1L, c.pre_grasp_frames), c.pre_grasp_frames, c.episodes,
                  c.episodes_never_visible);
    }
  });

  TrainCommandOptions train;
  int train_exit = 0;
  CLI::App* train_cmd = app.add_subcommand(
      "train",
      "train tinyvla (SpaceVLA's small VLA, libtorch on the CPU) on a `spacevla collect` dataset: marked frame + "
      "instruction + robot state -> a chunk of future 7-DoF actions in OpenVLA's 256-bin tokenization. Writes --out: "
      "best/ and last/ checkpoints (policy_server --backend tinyvla --checkpoint DIR), training.json, loss_curve.png");
  train_cmd->add_option("--data", train.data_dir, "dataset folder written by spacevla collect")->required();
  train_cmd->add_option("--out", train.out_dir, "output folder")->capture_default_str();
  train_cmd->add_option("--epochs", train.train.epochs, "passes over the training split at most")->capture_default_str();
  train_cmd->add_option("--budget-min", train.train.budget_minutes,
                        "wall-clock budget in minutes (0: none); the learning-rate decay follows the clock to end with it")
      ->capture_default_str();
  train_cmd->add_option("--seed", train.train.seed, "initialisation, shuffling and augmentation seed")->capture_default_str();
  train_cmd->add_option("--threads", train.threads, "intra-op threads")->capture_default_str();
  train_cmd->add_option("--batch", train.train.batch, "batch size")->capture_default_str();
  train_cmd->add_option("--lr", train.train.learning_rate, "initial learning rate (AdamW, cosine decay)")->capture_default_str();
  train_cmd->add_option("--image-size", train.model.image_size, "network input side, pixels (frames are area-averaged down)")
      ->capture_default_str();
  train_cmd->add_option("--chunk", train.model.chunk, "future actions predicted per step")->capture_default_str();
  train_cmd->add_option("--keypoints", train.model.keypoints, "spatial-softmax keypoints")->capture_default_str();
  train_cmd->add_option("--keypoint-log-temperature", train.model.keypoint_log_temperature,
                        "initial log scale of the spatial-softmax maps (0: flat keypoint maps at the start)")
      ->capture_default_str();
  train_cmd->add_option("--shift-px", train.train.shift_px, "random-shift augmentation, +- pixels at the input size")
      ->capture_default_str();
  train_cmd->add_option("--keypoint-weight", train.train.keypoint_weight,
                        "weight of the loss that puts keypoints 0 / 1 / 2 on the grasp mark, the place mark and the "
                        "TCP's image (0: off)")
      ->capture_default_str();
  train_cmd->add_flag("--depth", train.model.use_depth,
                      "also feed the depth (a dataset from collect --depth): a sixth input channel and a 3D point per "
                      "keypoint; with --init from a checkpoint without depth, its weights grow into the new network");
  train_cmd->add_option("--gripper-change-weight", train.train.gripper_change_weight,
                        "weight of the gripper's loss where its label differs from the gripper's state (the start of "
                        "a close or a release; 1: like every other frame)")
      ->check(CLI::Range(0.0, 100.0))->capture_default_str();
  train_cmd->add_option("--tilt-weight", train.train.tilt_weight,
                        "weight of the roll and pitch losses where the label tilts the tool (|droll| or |dpitch| of "
                        "at least 0.055 rad: a side grasp's tilt, at the 0.06 rad step limit; 1: like every other frame)")
      ->check(CLI::Range(0.0, 100.0))->capture_default_str();
  train_cmd->add_option("--fovea", train.model.fovea_size,
                        "also feed a window of this many full-frame pixels around the TCP's image (the measured TCP "
                        "projected through the recording camera; 0: none, 64 is about 25 cm on the table) to a second "
                        "encoder; with --init from a checkpoint without one, its weights grow into the new network")
      ->capture_default_str();
  train_cmd->add_option("--mark-window", train.model.mark_window_size,
                        "also feed a window of this many full-frame pixels centred on the grasp mark (its green "
                        "pixels in the marked frame; after the grasp, on the TCP) to a third encoder; needs --fovea "
                        "(0: none, 64 is about 25 cm on the table); with --init from a checkpoint without one, its "
                        "weights grow into the new network")
      ->check(CLI::NonNegativeNumber)->capture_default_str();
  train_cmd->add_option("--fovea-shift-px", train.fovea_shift_px,
                        "random shift of the fovea window while training, +- full-frame pixels")
      ->capture_default_str();
  train_cmd->add_option("--mixture", train.model.mixture_components, "Gaussians per action dimension in the bin head")
      ->capture_default_str();
  train_cmd->add_option("--init", train.init_dir, "start from this checkpoint folder's weights (same network and data)");
  train_cmd->add_option("--eval-episodes", train.eval_episodes,
                        "closed-loop episodes (the val split's seeds) after the demonstrations' epochs and after each DAgger "
                        "round; the best checkpoint is then chosen by their full-task success")->capture_default_str();
  train_cmd->add_option("--dagger-rounds", train.dagger_rounds,
                        "DAgger rounds: roll the policy out on fresh seeds, the expert labels every visited state, retrain")
      ->capture_default_str();
  train_cmd->add_option("--dagger-episodes", train.dagger_episodes, "rollouts per DAgger round")->capture_default_str();
  train_cmd->add_option("--dagger-epochs", train.dagger_epochs, "epochs after each DAgger round")->capture_default_str();
  train_cmd->add_option("--dagger-max-steps", train.dagger_max_steps, "control steps per DAgger rollout at most")
      ->capture_default_str();
  train_cmd->add_option("--workers", train.workers, "closed-loop episodes in parallel")->capture_default_str();
  train_cmd->add_option("--assets", train.assets_dir, "asset folder (closed-loop runs)");
  bool no_proprio = false;
  train_cmd->add_flag("--no-proprio", no_proprio, "image and instruction only (no TCP pose / gripper input)");
  bool no_proprio_orientation = false;
  train_cmd->add_flag("--no-proprio-orientation", no_proprio_orientation,
                      "feed the TCP's position, gripper and stage but not its orientation, so that the network reads "
                      "the tool's tilt and turn from the image (with the shipped recipe: no better in closed loop, "
                      "assets/policies/README.md)")
      ->excludes("--no-proprio");
  train_cmd->add_flag("--quiet", train.quiet, "no progress line");
  train_cmd->callback([&] {
    train.model.use_proprio = !no_proprio;
    train.model.proprio_orientation = !no_proprio_orientation;
    train_exit = run_train(train);
  });

  std::string rollout_checkpoint, rollout_camera = "static", rollout_json;
  int rollout_episodes = 10;
  uint64_t rollout_seed = 1;
  bool rollout_no_anchors = false;
  ClosedLoopOptions rollout;
  CLI::App* rollout_cmd = app.add_subcommand(
      "rollout",
      "closed-loop episodes of a tinyvla checkpoint in the simulator (the policy acts on the anchor-marked frames; "
      "seeds --seed .. --seed+N-1): per episode whether it grasped and placed, the gripper's closest approach to the "
      "grasp anchor and where it first closed; a summary line; --json writes it all");
  rollout_cmd->add_option("--checkpoint", rollout_checkpoint, "checkpoint folder (spacevla train's best/)")->required();
  rollout_cmd->add_option("--episodes", rollout_episodes, "episodes")->capture_default_str();
  rollout_cmd->add_option("--seed", rollout_seed, "first episode seed")->capture_default_str();
  rollout_cmd->add_option("--camera", rollout_camera, "static, jitter or orbit")
      ->check(CLI::IsMember({"static", "jitter", "orbit"}))->capture_default_str();
  rollout_cmd->add_option("--max-steps", rollout.max_steps, "control steps per episode")->capture_default_str();
  rollout_cmd->add_option("--workers", rollout.workers, "episodes in parallel")->capture_default_str();
  rollout_cmd->add_flag("--no-anchors", rollout_no_anchors, "unmarked frames (for a no-anchor checkpoint)");
  spacevla::tinyvla::TinyVlaPolicyOptions rollout_policy;
  rollout_cmd->add_option("--ensemble-decay", rollout_policy.ensemble_decay,
                          "temporal ensemble: weight exp(-decay * age) of each past chunk's prediction")
      ->check(CLI::NonNegativeNumber)->capture_default_str();
  rollout_cmd->add_option("--json", rollout_json, "write the per-episode results here");
  rollout_cmd->add_option("--trace", rollout.trace_path,
                          "write one JSON line per step here: TCP position and offset from the grasp anchor, the object's "
                          "offset from the place anchor, the executed action and what the re-planning expert would "
                          "have done (it never acts)");
  rollout_cmd->callback([&] {
    for (int i = 0; i < rollout_episodes; ++i) rollout.seeds.push_back(rollout_seed + static_cast<uint64_t>(i));
    rollout.camera = spacevla::sim_backend::parse_camera_motion(rollout_camera);
    rollout.anchors = !rollout_no_anchors;
    rollout.assets_dir = SPACEVLA_ASSETS_DIR;
    (void)spacevla::tinyvla::load_checkpoint(rollout_checkpoint);  // a bad folder fails here, before any episode
    const int threads = std::max(1, 2 / std::max(1, rollout.workers));
    const ClosedLoopSummary s = run_closed_loop(
        [&] {
          spacevla::tinyvla::TinyVlaPolicyOptions po = rollout_policy;
          po.threads = threads;
          return std::make_unique<spacevla::tinyvla::TinyVlaPolicy>(rollout_checkpoint, po);
        },
        rollout, [](const ClosedLoopEpisode& e) {
          std::printf("seed %-6llu %-9s %-13s grasp %-3s full %-3s closest %5.1f cm  first close %5.1f cm  %3d steps  %s\n",
                      static_cast<unsigned long long>(e.seed), e.object.c_str(), e.affordance.c_str(),
                      e.grasp_success ? "yes" : "no", e.full_success ? "yes" : "no", 100 * e.closest_to_grasp_m,
                      e.first_close_from_grasp_m < 0 ? -1.0 : 100 * e.first_close_from_grasp_m, e.steps,
                      e.end_reason.c_str());
          std::fflush(stdout);
        });
    std::printf("%s: full task %d/%zu, grasp %d/%zu\n", rollout_checkpoint.c_str(), s.full_successes(),
                s.episodes.size(), s.grasp_successes(), s.episodes.size());
    if (!rollout_json.empty()) {
      nlohmann::json rows = nlohmann::json::array();
      for (const auto& e : s.episodes) rows.push_back(episode_json(e));
      std::ofstream(rollout_json) << nlohmann::json{{"checkpoint", rollout_checkpoint}, {"camera", rollout_camera},
                                                    {"ensemble_decay", rollout_policy.ensemble_decay},
                                                    {"max_steps", rollout.max_steps},
                                                    {"full_success", s.full_successes()},
                                                    {"grasp_success", s.grasp_successes()}, {"episodes", rows}}
                                         .dump(1)
                                  << "\n";
    }
  });

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const spacevla::loop::RpcError& e) {
    std::cerr << "spacevla: " << e.what() << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "spacevla: " << e.what() << std::endl;
    return 1;
  }
  return train_exit;
}
