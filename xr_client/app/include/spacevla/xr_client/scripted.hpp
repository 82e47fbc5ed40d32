// A scripted XR user: the XR client replaying a generated headset trace on the simulated headset,
// for callers that author anchors "as the XR user would" without a person (the demo, benchmarks).
#pragma once

#include <Eigen/Geometry>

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

// Writes a headset trace that points the controller along each world ray in turn (mapped into STAGE
// with T_world_stage) and presses select on each: 0.3 s aiming, select held 0.1 s, 0.1 s released.
void write_selection_trace(const std::string& path, const Eigen::Isometry3d& T_world_stage,
                           const std::vector<ScriptedRay>& rays);

// Runs the XR client on the simulated headset (through the OpenXR loader) with that trace, written
// to `trace_path`: the first ray's select makes the grasp anchor, the second the place anchor.
// Sets XR_RUNTIME_JSON and SIM_HEADSET_TRACE for this process.
RunResult run_scripted_selection(const AppOptions& options, const std::vector<ScriptedRay>& rays,
                                 const std::string& trace_path, std::ostream& out, std::ostream& err);

}  // namespace spacevla::xr_client
