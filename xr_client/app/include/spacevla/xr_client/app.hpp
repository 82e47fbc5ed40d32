// The SpaceVLA XR client: an OpenXR 1.0 application that lets a user select the grasp and the place
// anchor by pointing the right controller's aim ray at the scene. Each frame it locates the aim pose
// in the STAGE space, maps it into the robot world with T_world_stage and ray-casts through the anchor
// server; select makes the grasp anchor (first) and the place anchor (second), undo removes the last.
// The headset pulses when the ray starts hitting an object and when an anchor is placed; anchors
// other clients make show up live (WatchAnchors).
//
// Graphics: with XR_MND_headless the session has no graphics binding and submits no layers. Otherwise
// (or with graphics = "opengl") it is an XR_KHR_opengl_enable session that shows the user the scene in
// the headset: the anchor server's scene rebuilt in MuJoCo and rendered per eye (scene_view.hpp), with
// the ray, the hit point and the anchors, submitted as a projection layer from one GL swapchain per eye.
//
// Session state changes, lost tracking, a runtime that refuses to create the session (retried) and an
// anchor server that goes away (reconnected, selects refused meanwhile) are reported, never fatal.
#pragma once

#include <Eigen/Geometry>

#include <chrono>
#include <cstdint>
#include <functional>
#include <iostream>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "spacevla/v1/anchor.pb.h"
#include "spacevla/xr_client/anchor_link.hpp"
#include "spacevla/xr_client/calibration.hpp"

namespace spacevla::xr_client {

struct AppOptions {
  LinkOptions link;
  std::string author = "xr_client";
  double radius_m = 0.02;                      // grasp anchors (and place anchors unless set below)
  double place_radius_m = 0.0;                 // 0 = radius_m
  std::set<std::string> support_objects{"table"};
  Eigen::Isometry3d T_world_stage = default_T_world_stage();
  int session_attempts = 5;                    // xrCreateSession tries before giving up
  std::chrono::milliseconds retry_delay{500};  // between them
  int64_t max_frames = 0;                      // ask the runtime to end the session after this many; 0 = never
  bool quiet = false;                          // no per-event messages (errors still go out)
  // Calibration mode: instead of placing anchors, each select records the controller's position in
  // STAGE while the user touches calibration_points_world[k] in turn; after the last one T_world_stage
  // is solved (Umeyama), written to calibration_out (the --calibration file format) and the session ends.
  std::vector<Eigen::Vector3d> calibration_points_world;
  std::string calibration_out;
  // auto: headless when the runtime offers XR_MND_headless, else an OpenGL session; headless; opengl.
  std::string graphics = "auto";
  // The OpenGL session's binding. auto: EGL (XR_MNDX_egl_enable) when the runtime offers it, else Xlib
  // (GLX on $DISPLAY); egl; xlib.
  std::string gl_binding = "auto";
  std::string assets_dir;   // the view's meshes and robot; empty: the build's assets/ folder
  bool eye_shadows = false; // MuJoCo's shadow pass in the headset view (doubles the CPU render time)
};

// Exit codes of run().
enum ExitCode : int {
  kExitOk = 0,
  kExitXrError = 1,          // an OpenXR call failed unexpectedly
  kExitNoRuntime = 2,        // no runtime could be loaded (see the XR_RUNTIME_JSON hint)
  kExitNoHeadless = 3,       // the runtime offers neither XR_MND_headless nor XR_KHR_opengl_enable (or not
                             // the one --graphics asks for)
  kExitSessionFailed = 4,    // xrCreateSession kept failing
  kExitSceneRefused = 5,     // the anchor server refused the scene (not found, bad token, ...)
  kExitGraphicsFailed = 6,   // the OpenGL path could not start (no X display / EGL, GL too old, view failed)
};

struct FrameReport {
  int64_t frame = 0;
  int64_t display_time_ns = 0;
  bool focused = false;
  bool tracked = false;
  bool server_available = true;
  std::optional<RayHit> hit;
  Eigen::Vector3d origin_world{0, 0, 0}, direction_world{0, 0, 0};
  double locate_raycast_us = 0.0;  // xrLocateSpace + world mapping + Raycast round trip
  double locate_us = 0.0;          // the xrLocateSpace + world mapping part alone
  bool raycast_done = false;
  bool rendered = false;           // a projection layer was submitted (OpenGL session, shouldRender)
  double render_eyes_ms = 0.0;     // both eyes: MuJoCo render + swapchain upload
};

struct RunResult {
  int exit_code = kExitOk;
  int64_t frames = 0;
  std::vector<v1::Anchor> anchors;  // made by this run and not undone
  int haptic_pulses = 0;
  int session_attempts = 0;
  std::vector<std::string> messages;  // every line said, without the "xr_client: " prefix
  std::optional<PointCalibration> calibration;  // calibration mode: the solved transform
  std::string graphics;      // "headless" or "opengl (EGL ...)" / "opengl (Xlib ...)"
  int64_t frames_rendered = 0;
};

class XrClientApp {
 public:
  // Progress goes to `out`; errors and refused actions to `err`.
  explicit XrClientApp(AppOptions options, std::ostream& out = std::cout, std::ostream& err = std::cerr);
  ~XrClientApp();
  XrClientApp(const XrClientApp&) = delete;
  XrClientApp& operator=(const XrClientApp&) = delete;

  // Called at the end of every frame, on the frame loop's thread.
  std::function<void(const FrameReport&)> on_frame;

  RunResult run();
  AnchorLink& link() { return *link_; }
  const AppOptions& options() const { return options_; }

 private:
  struct Xr;
  enum class Level { kInfo, kNotice, kError };  // info: not when quiet; notice: stdout always; error: stderr
  void say(const std::string& message, Level level = Level::kInfo);
  void frame();
  void interact(int64_t display_time, FrameReport* report);
  void pulse(double amplitude, int64_t duration_ns);
  void report_watch_changes();
  void calibrate_select(const Eigen::Vector3d& p_stage);
  bool poll_events();
  void start_graphics(uint64_t min_gl_version, uint64_t max_gl_version);
  void make_swapchains();
  void build_view(const v1::Scene& scene);
  bool render_views(int64_t display_time, FrameReport* report);

  AppOptions options_;
  std::ostream& out_;
  std::ostream& err_;
  std::unique_ptr<AnchorLink> link_;
  std::unique_ptr<Xr> xr_;
  RunResult result_;
};

// Human name of an XrResult ("XR_ERROR_RUNTIME_FAILURE"), without needing an instance.
std::string xr_result_name(int result);

}  // namespace spacevla::xr_client
