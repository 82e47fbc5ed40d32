#include "spacevla/xr_client/scripted.hpp"

#include <cstdlib>
#include <fstream>
#include <stdexcept>

#include "spacevla/projection/camera.hpp"
#include "trace.hpp"

namespace spacevla::xr_client {

std::string sim_headset_manifest() { return SIM_HEADSET_MANIFEST; }

Eigen::Isometry3d head_looking_at(const Eigen::Isometry3d& T_world_stage, const Eigen::Vector3d& head_world,
                                  const Eigen::Vector3d& target_world) {
  // projection's look-at (optical frame, world z up), in the OpenXR view's axes (MuJoCo's: -z forward,
  // y up), then in STAGE.
  const Eigen::Isometry3d T_world_view =
      projection::T_world_mjcam_from_optical(projection::look_at(head_world, target_world));
  return T_world_stage.inverse() * T_world_view;
}

void write_selection_trace(const std::string& path, const Eigen::Isometry3d& T_world_stage,
                           const std::vector<ScriptedRay>& rays, const ScriptedHeadset& headset) {
  std::ofstream out(path, std::ios::trunc);
  if (!out) throw std::runtime_error(path + ": cannot write the headset trace");
  out << "# sim_headset trace (xr_client/sim_headset/trace.hpp), written by the scripted XR user:\n"
      << "# t_s  head px py pz qw qx qy qz  aim px py pz qw qx qy qz  select undo tracked\n";
  const Eigen::Isometry3d T_stage_world = T_world_stage.inverse();
  double t_s = 0.0;
  for (const ScriptedRay& ray : rays) {
    sim_headset::TraceSample s;
    if (headset.look_at_world) {
      s.T_stage_head = head_looking_at(T_world_stage, headset.head_world, *headset.look_at_world);
    } else {
      s.T_stage_head.translation() = T_stage_world * headset.head_world;
    }
    const Eigen::Vector3d dir_stage = (T_stage_world.linear() * ray.direction_world).normalized();
    s.T_stage_aim.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d(0, 0, -1), dir_stage).toRotationMatrix();
    s.T_stage_aim.translation() = T_stage_world * ray.origin_world;
    for (const auto& [dt, select] : {std::pair{0.0, false}, {0.3, true}, {0.4, false}}) {
      s.t_s = t_s + dt;
      s.select = select;
      out << sim_headset::format_trace_line(s) << "\n";
    }
    t_s += 0.5;
  }
}

RunResult run_scripted_selection(const AppOptions& options, const std::vector<ScriptedRay>& rays,
                                 const std::string& trace_path, std::ostream& out, std::ostream& err,
                                 const ScriptedHeadset& headset) {
  write_selection_trace(trace_path, options.T_world_stage, rays, headset);
  ::setenv("XR_RUNTIME_JSON", SIM_HEADSET_MANIFEST, 1);
  ::setenv("SIM_HEADSET_TRACE", trace_path.c_str(), 1);
  for (const char* k : {"SIM_HEADSET_REALTIME", "SIM_HEADSET_FAIL_CREATE_SESSION", "SIM_HEADSET_UNFOCUSED",
                        "SIM_HEADSET_PROFILE", "SIM_HEADSET_NO_HEADLESS", "SIM_HEADSET_CAPTURE",
                        "SIM_HEADSET_CAPTURE_DIR", "SIM_HEADSET_EYE_SIZE"})
    ::unsetenv(k);
  AppOptions o = options;
  if (!headset.capture_dir.empty()) {
    ::setenv("SIM_HEADSET_CAPTURE_DIR", headset.capture_dir.c_str(), 1);
    const std::string size = std::to_string(headset.eye_px) + "x" + std::to_string(headset.eye_px);
    ::setenv("SIM_HEADSET_EYE_SIZE", size.c_str(), 1);
    o.graphics = "opengl";
    o.gl_binding = "egl";
  } else {
    o.graphics = "headless";
  }
  XrClientApp app(o, out, err);
  return app.run();
}

}  // namespace spacevla::xr_client
