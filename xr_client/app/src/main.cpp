// spacevla_xr: select grasp and place anchors in VR by pointing the right controller at the scene served
// by an anchor server: headless (XR_MND_headless) or showing the scene in the headset (XR_KHR_opengl_enable).
#include <CLI/CLI.hpp>

#include <iostream>

#include "spacevla/xr_client/app.hpp"

int main(int argc, char** argv) {
  using namespace spacevla::xr_client;
  AppOptions o;
  std::string calibration;
  std::vector<std::string> support{"table"};
  int retry_ms = static_cast<int>(o.retry_delay.count());
  CLI::App app{
      "SpaceVLA XR client: point the right controller's aim ray at an object and press select to place the\n"
      "grasp anchor, again at the table (or an object) for the place anchor; undo removes the last one.\n"
      "The OpenXR loader picks the runtime: the system's active one, or XR_RUNTIME_JSON=<manifest>\n"
      "(the simulated headset: XR_RUNTIME_JSON=build/xr_client/sim_headset/sim_headset.json with\n"
      "SIM_HEADSET_TRACE=<trace file>).\n"
      "With an OpenGL session the headset shows the scene (MuJoCo, per eye), the ray, the hit point and the\n"
      "anchors; the simulated headset saves what it showed with SIM_HEADSET_CAPTURE_DIR=<dir>."};
  app.add_option("--server", o.link.address, "anchor server host:port")->capture_default_str();
  app.add_option("--token", o.link.token, "bearer token for the anchor server (default: $SPACEVLA_TOKEN)")
      ->envname("SPACEVLA_TOKEN");
  app.add_option("--scene", o.link.scene_id, "scene on the anchor server")->capture_default_str();
  app.add_option("--author", o.author, "author recorded with the anchors")->capture_default_str();
  app.add_option("--radius", o.radius_m, "anchor radius, metres")->capture_default_str()->check(CLI::Range(1e-4, 1.0));
  app.add_option("--calibration", calibration,
                 "JSON file with T_world_stage, or 3+ touched point pairs solved by Umeyama (default: stage floor "
                 "0.75 m below the world origin, stage -z = world +y)");
  app.add_option("--support", support, "objects that carry place anchors but are never grasped")
      ->capture_default_str();
  app.add_option("--session-attempts", o.session_attempts, "xrCreateSession tries before giving up")
      ->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--retry-ms", retry_ms, "wait between xrCreateSession tries, ms")->capture_default_str();
  app.add_option("--max-frames", o.max_frames, "end the session after this many frames (0: when the runtime ends it)")
      ->capture_default_str();
  app.add_flag("--quiet", o.quiet, "only errors and anchor changes");
  app.add_option("--graphics", o.graphics,
                 "auto: headless when the runtime offers XR_MND_headless, else OpenGL; headless; opengl (show the "
                 "scene in the headset)")
      ->capture_default_str()->check(CLI::IsMember({"auto", "headless", "opengl"}));
  app.add_option("--gl-binding", o.gl_binding,
                 "OpenGL session binding. auto: EGL (XR_MNDX_egl_enable, no window system) when offered, else Xlib; "
                 "egl; xlib (GLX on $DISPLAY: SteamVR, Xvfb)")
      ->capture_default_str()->check(CLI::IsMember({"auto", "egl", "xlib"}));
  app.add_option("--assets", o.assets_dir, "assets folder with meshes/ and robots/ for the headset view")
      ->capture_default_str();
  app.add_flag("--eye-shadows", o.eye_shadows, "draw shadows in the headset view (about twice the CPU render time)");
  std::vector<double> touch;
  app.add_option("--calibrate", o.calibration_out,
                 "calibration mode: touch the --touch world points in turn (select at each), solve T_world_stage "
                 "(Umeyama) and write it to this file");
  app.add_option("--touch", touch, "world points for --calibrate, x y z each (at least 3 points, not collinear)")
      ->expected(-1);
  app.footer(
      "Exit status: 0 the session ended normally, 1 an OpenXR call failed, 2 no OpenXR runtime could be loaded,\n"
      "3 the runtime offers neither XR_MND_headless nor XR_KHR_opengl_enable (or not the --graphics asked for),\n"
      "4 xrCreateSession kept failing, 5 the anchor server refused the scene, 6 the OpenGL path could not start\n"
      "(no X display or EGL, GL too old, the headset view could not be built).");
  CLI11_PARSE(app, argc, argv);
  o.retry_delay = std::chrono::milliseconds(retry_ms);
  if (!o.calibration_out.empty()) {
    if (touch.size() < 9 || touch.size() % 3 != 0) {
      std::cerr << "xr_client: --touch: expected 3 or more points as x y z triples, got " << touch.size()
                << " numbers" << std::endl;
      return 1;
    }
    for (size_t i = 0; i + 2 < touch.size(); i += 3) o.calibration_points_world.emplace_back(touch[i], touch[i + 1], touch[i + 2]);
  }
  o.support_objects = std::set<std::string>(support.begin(), support.end());
  if (!calibration.empty()) {
    try {
      PointCalibration solved;
      solved.rms_residual_m = -1.0;
      o.T_world_stage = load_T_world_stage(calibration, &solved);
      if (solved.rms_residual_m >= 0.0) {
        std::cout << "xr_client: calibration from touched points, RMS residual " << solved.rms_residual_m * 1000.0
                  << " mm (max " << solved.max_residual_m * 1000.0 << " mm)" << std::endl;
      }
    } catch (const CalibrationError& e) {
      std::cerr << "xr_client: " << e.what() << std::endl;
      return 1;
    }
  }
  XrClientApp client(o);
  return client.run().exit_code;
}
