// A scripted XR user: the XR client replaying a generated headset trace on the simulated headset,
// for callers that author anchors "as the XR user would" without a person (the demo, benchmarks).
#pragma once

#include <Eigen/Geometry>

#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "spacevla/xr_client/app.hpp"

namespace spacevla::xr_client {

struct ScriptedRay {
  Eigen::Vector3d origin_world{0, 0, 0};
  Eigen::Vector3d direction_world{0, 0, -1};
};

// The manifest of the simulated headset this build made (XR_RUNTIME_JSON points the loader at it).
std::string sim_headset_manifest();

// Where the scripted user's head is and looks (world frame), and what the headset shows.
struct ScriptedHeadset {
  Eigen::Vector3d head_world{0.0, -0.4, 0.85};      // default: level, looking along world +y
  std::optional<Eigen::Vector3d> look_at_world;     // none: level along world +y
  // Non-empty: an OpenGL session (EGL binding) that shows the scene, and the headset saves the frames in
  // which select goes down (both eyes side by side) as PNGs here, with captures.jsonl.
  std::string capture_dir;
  int eye_px = 512;  // per-eye image side when showing the scene
};

// T_stage_head of a head at `head_world` looking at `target_world` (y up, level horizon).
Eigen::Isometry3d head_looking_at(const Eigen::Isometry3d& T_world_stage, const Eigen::Vector3d& head_world,
                                  const Eigen::Vector3d& target_world);

// Writes a headset trace that points the controller along each world ray in turn (mapped into STAGE
// with T_world_stage) and presses select on each: 0.3 s aiming, select held 0.1 s, 0.1 s released.
void write_selection_trace(const std::string& path, const Eigen::Isometry3d& T_world_stage,
                           const std::vector<ScriptedRay>& rays, const ScriptedHeadset& headset = {});

// Runs the XR client on the simulated headset (through the OpenXR loader) with that trace, written
// to `trace_path`: the first ray's select makes the grasp anchor, the second the place anchor.
// Sets XR_RUNTIME_JSON, SIM_HEADSET_TRACE (and the capture variables) for this process.
RunResult run_scripted_selection(const AppOptions& options, const std::vector<ScriptedRay>& rays,
                                 const std::string& trace_path, std::ostream& out, std::ostream& err,
                                 const ScriptedHeadset& headset = {});

}  // namespace spacevla::xr_client
