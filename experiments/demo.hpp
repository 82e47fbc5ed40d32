// `spacevla demo`: the main job on embedded defaults. Starts the anchor server (or uses --server), runs
// one MuJoCo pick-and-place episode of the scripted expert under a moving (orbiting) camera, and marks
// every observation with the anchor masks the server re-projects for that step's camera and object
// pose (loop/'s EpisodeRunner with an AnchorMarker: green grasp decal until the grasp is done, then
// only the blue place anchor). Before the episode it authors the same two anchors the way an XR user
// does, by ray-casting (CreateAnchor with a RayPlacement) into a copy of the scene, and checks they land
// within kRayAuthoringToleranceM of the episode's anchors.
//
// Outputs in out_dir: frame_XXX.png (the marked frame of every step), demo.avi (the same frames,
// Motion-JPEG at the 10 Hz control rate), contact_sheet.png (captioned tiles across the episode),
// headset_grasp_select.png / headset_place_select.png (the simulated headset's view, left eye | right
// eye, in the frame of each select; not written where the simulator renders with OSMesa),
// summary.json (episode, anchors, task outcome, per-frame mask statistics, timings), anchors.db (the
// in-process server's store).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace spacevla::experiments {

inline constexpr double kRayAuthoringToleranceM = 0.005;
inline constexpr int kDemoExitTaskFailed = 3;  // run_demo's code when the expert fails the episode

struct DemoOptions {
  std::string out_dir = "out/demo";
  std::string assets_dir;        // defaults to the source tree's assets/
  std::string server;            // host:port of a running anchor server; empty = start one in-process
  std::string token;             // bearer token for --server
  std::string mode = "decal";    // decal | disk | fixed
  // The episode: mug by its handle, seed 3. Picked among mug / saucepan handle seeds 0-12 (all but three
  // of which the expert completes) because the expert completes it (~80 steps) and the handle faces the
  // orbit's start, so the grasp decal is visible in every pre-grasp frame.
  uint64_t seed = 3;
  std::string object = "mug";
  std::string affordance = "handle";
  std::string camera = "orbit";  // orbit | jitter | static
  int max_steps = 300;           // control steps (10 Hz); 30 s is the task's time limit
  double expert_step_m = 0.03;   // expert translation per step
  int width = 320;
  int height = 240;
  double alpha = 0.5;
  std::string hidden = "ghost";  // ghost | hide | solid: how the hidden part of an anchor is drawn
  int tiles = 12;                // contact-sheet tiles
  std::vector<int> sheet_steps;  // the contact sheet's steps instead of `tiles` spread ones (when given)
  bool quiet = false;            // no per-step lines on stdout
};

// Returns the process exit code: 0, or kDemoExitTaskFailed (after writing every output and a message
// on stderr) when the expert fails the task. Throws std::invalid_argument on bad options (naming the
// option), loop::RpcError / std::runtime_error on failed calls or writes.
int run_demo(const DemoOptions& options);

}  // namespace spacevla::experiments
