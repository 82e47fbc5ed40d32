#include "spacevla/xr_client/app.hpp"

#include <openxr/openxr.h>
#define XR_USE_GRAPHICS_API_OPENGL 1  // swapchain image and requirements structs (no GL header needed)
#include <openxr/openxr_platform.h>
#include <openxr/openxr_reflection.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <thread>

#include "gl_display.hpp"
#include "scene_view.hpp"
#include "spacevla/xr_client/selection.hpp"

namespace spacevla::xr_client {

std::string xr_result_name(int result) {
  switch (static_cast<XrResult>(result)) {
#define SPACEVLA_XR_RESULT_CASE(name, value) \
  case name: return #name;
    XR_LIST_ENUM_XrResult(SPACEVLA_XR_RESULT_CASE)
#undef SPACEVLA_XR_RESULT_CASE
    default: return "XrResult " + std::to_string(result);
  }
}

namespace {

const char* state_name(XrSessionState s) {
  switch (s) {
#define SPACEVLA_XR_STATE_CASE(name, value) \
  case name: return #name;
    XR_LIST_ENUM_XrSessionState(SPACEVLA_XR_STATE_CASE)
#undef SPACEVLA_XR_STATE_CASE
    default: return "XR_SESSION_STATE_?";
  }
}

// A failed OpenXR call that ends the run with `exit_code`.
struct XrFailure {
  int exit_code;
  std::string message;
};

void check(XrResult r, const char* call) {
  if (XR_FAILED(r)) throw XrFailure{kExitXrError, std::string(call) + " failed: " + xr_result_name(r)};
}

std::string fmt3(const Eigen::Vector3d& v) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "(%.4f, %.4f, %.4f)", v.x(), v.y(), v.z());
  return buf;
}

const char* kind_name(v1::AnchorKind k) { return k == v1::GRASP ? "grasp" : k == v1::PLACE ? "place" : "?"; }

constexpr const char* kRuntimeHint =
    "install an OpenXR runtime (Monado, SteamVR) and make it the active one, or point the loader at a runtime "
    "manifest: XR_RUNTIME_JSON=<build>/xr_client/sim_headset/sim_headset.json for the simulated headset";

constexpr const char* kEglEnableExtension = "XR_MNDX_egl_enable";  // its macros need the EGL headers

}  // namespace

// Everything OpenXR the app holds, destroyed child-first. The GL context is declared first so that it
// outlives the session and the swapchains made in it (members are destroyed in reverse order).
struct XrClientApp::Xr {
  std::unique_ptr<XrGlContext> gl;  // OpenGL session only
  std::unique_ptr<SceneView> view;
  struct Eye {
    XrSwapchain swapchain = XR_NULL_HANDLE;
    std::vector<uint32_t> images;
    int32_t width = 0, height = 0;
  };
  std::array<Eye, 2> eyes;
  cv::Mat3b upload_scratch;
  std::array<XrCompositionLayerProjectionView, 2> projection_views{};
  XrCompositionLayerProjection layer{XR_TYPE_COMPOSITION_LAYER_PROJECTION};
  XrInstance instance = XR_NULL_HANDLE;
  XrSystemId system = XR_NULL_SYSTEM_ID;
  XrSession session = XR_NULL_HANDLE;
  XrSpace stage = XR_NULL_HANDLE;
  XrSpace aim_space = XR_NULL_HANDLE;
  XrActionSet action_set = XR_NULL_HANDLE;
  XrAction aim = XR_NULL_HANDLE, select = XR_NULL_HANDLE, undo = XR_NULL_HANDLE, haptic = XR_NULL_HANDLE;
  XrPath right_hand = XR_NULL_PATH;
  XrSessionState state = XR_SESSION_STATE_UNKNOWN;
  bool running = false;
  bool exit_requested = false;
  bool done = false;

  // Per-frame memory, kept between frames.
  bool tracked = true;
  bool last_frame_focused = true;
  bool server_up = true;
  std::optional<RayHit> hit;
  Eigen::Vector3d origin_world{0, 0, 0}, direction_world{0, 0, 0};
  Eigen::Vector3d origin_stage{0, 0, 0};
  std::vector<Eigen::Vector3d> calibration_stage;  // touched points so far (calibration mode)
  std::unique_ptr<Selection> selection;
  std::set<std::string> own_ids;

  ~Xr() {
    // The view's renderer makes its own EGL context current to free its GL objects: ours (maybe GLX)
    // must not be current then (one API per thread). The runtime binds ours again for the swapchains.
    if (gl) gl->release();
    view.reset();
    for (Eye& e : eyes) {
      if (e.swapchain) xrDestroySwapchain(e.swapchain);  // the runtime binds our context if it is not current
    }
    if (aim_space) xrDestroySpace(aim_space);
    if (stage) xrDestroySpace(stage);
    if (session) xrDestroySession(session);
    if (action_set) xrDestroyActionSet(action_set);  // destroys its actions
    if (instance) xrDestroyInstance(instance);
  }

  XrPath path(const char* s) const {
    XrPath p = XR_NULL_PATH;
    check(xrStringToPath(instance, s, &p), "xrStringToPath");
    return p;
  }
};

XrClientApp::XrClientApp(AppOptions options, std::ostream& out, std::ostream& err)
    : options_(std::move(options)), out_(out), err_(err), link_(std::make_unique<AnchorLink>(options_.link)) {}

XrClientApp::~XrClientApp() = default;

void XrClientApp::say(const std::string& message, Level level) {
  result_.messages.push_back(message);
  if (level == Level::kError) {
    err_ << "xr_client: " << message << std::endl;
  } else if (level == Level::kNotice || !options_.quiet) {
    out_ << "xr_client: " << message << std::endl;
  }
}

RunResult XrClientApp::run() {
  result_ = RunResult{};
  xr_ = std::make_unique<Xr>();
  xr_->selection = std::make_unique<Selection>(options_.support_objects);
  Xr& x = *xr_;
  try {
    // ---- the anchor server: a refused scene is fatal, an absent server is not (we retry per frame).
    const bool calibrating = !options_.calibration_points_world.empty();
    const grpc::Status scene = calibrating ? grpc::Status::OK : link_->check_scene();
    if (!scene.ok() && !is_transport_failure(scene)) {
      throw XrFailure{kExitSceneRefused, "the anchor server at " + options_.link.address + " refused scene '" +
                                             options_.link.scene_id + "': " + status_code_name(scene.error_code()) +
                                             ": " + scene.error_message()};
    }
    if (!scene.ok()) {
      x.server_up = false;
      say("anchor server at " + options_.link.address + " unavailable (" + status_code_name(scene.error_code()) +
          "); retrying every frame");
    }
    if (!calibrating) link_->start_watch();

    // ---- instance: XR_MND_headless when the runtime offers it.
    uint32_t count = 0;
    XrResult r = xrEnumerateInstanceExtensionProperties(nullptr, 0, &count, nullptr);
    std::vector<XrExtensionProperties> exts;
    if (XR_SUCCEEDED(r)) {
      exts.resize(count, XrExtensionProperties{XR_TYPE_EXTENSION_PROPERTIES});
      r = xrEnumerateInstanceExtensionProperties(nullptr, count, &count, exts.data());
    }
    if (XR_FAILED(r)) {
      const char* json = std::getenv("XR_RUNTIME_JSON");
      throw XrFailure{kExitNoRuntime, "no OpenXR runtime could be loaded (" + xr_result_name(r) + ")" +
                                          (json ? std::string(" from XR_RUNTIME_JSON=") + json : std::string()) +
                                          ": " + kRuntimeHint};
    }
    bool headless = false, opengl = false, egl = false;
    for (const auto& e : exts) {
      headless |= std::strcmp(e.extensionName, XR_MND_HEADLESS_EXTENSION_NAME) == 0;
      opengl |= std::strcmp(e.extensionName, XR_KHR_OPENGL_ENABLE_EXTENSION_NAME) == 0;
      egl |= std::strcmp(e.extensionName, kEglEnableExtension) == 0;
    }
    const std::string& mode = options_.graphics;
    bool use_gl = false;
    if (mode == "headless" || (mode == "auto" && headless)) {
      if (!headless) {
        throw XrFailure{kExitNoHeadless, std::string("--graphics headless: the runtime offers no XR_MND_headless") +
                                             (opengl ? " (it offers XR_KHR_opengl_enable: try --graphics opengl)" : "")};
      }
    } else if (mode == "opengl" || mode == "auto") {
      if (!opengl) {
        throw XrFailure{kExitNoHeadless, "the runtime offers neither XR_MND_headless nor XR_KHR_opengl_enable" +
                                             std::string(mode == "opengl" ? " (--graphics opengl)" : "") +
                                             "; run against a runtime with one of them, e.g. the simulated headset"};
      }
      use_gl = true;
    } else {
      throw XrFailure{kExitXrError, "--graphics: '" + mode + "' is not auto, headless or opengl"};
    }
    GlBindingKind binding_kind = GlBindingKind::kEgl;
    std::vector<const char*> enabled;
    if (use_gl) {
      const std::string& b = options_.gl_binding;
      if (b == "egl" || (b == "auto" && egl)) {
        if (!egl) {
          throw XrFailure{kExitNoHeadless, "--gl-binding egl: the runtime offers no XR_MNDX_egl_enable; try --gl-binding "
                                           "xlib with an X display"};
        }
        binding_kind = GlBindingKind::kEgl;
      } else if (b == "xlib" || b == "auto") {
        binding_kind = GlBindingKind::kXlib;
      } else {
        throw XrFailure{kExitXrError, "--gl-binding: '" + b + "' is not auto, egl or xlib"};
      }
      enabled.push_back(XR_KHR_OPENGL_ENABLE_EXTENSION_NAME);
      if (binding_kind == GlBindingKind::kEgl) enabled.push_back(kEglEnableExtension);
    } else {
      enabled.push_back(XR_MND_HEADLESS_EXTENSION_NAME);
    }
    XrInstanceCreateInfo ici{XR_TYPE_INSTANCE_CREATE_INFO};
    std::snprintf(ici.applicationInfo.applicationName, sizeof ici.applicationInfo.applicationName, "spacevla_xr_client");
    ici.applicationInfo.applicationVersion = 1;
    std::snprintf(ici.applicationInfo.engineName, sizeof ici.applicationInfo.engineName, "spacevla");
    ici.applicationInfo.apiVersion = XR_MAKE_VERSION(1, 0, 0);
    ici.enabledExtensionCount = static_cast<uint32_t>(enabled.size());
    ici.enabledExtensionNames = enabled.data();
    r = xrCreateInstance(&ici, &x.instance);
    if (XR_FAILED(r)) {
      x.instance = XR_NULL_HANDLE;
      throw XrFailure{kExitNoRuntime, "xrCreateInstance failed (" + xr_result_name(r) +
                                          "): the runtime could not start (its own message, if any, is above); " +
                                          kRuntimeHint};
    }
    XrInstanceProperties ip{XR_TYPE_INSTANCE_PROPERTIES};
    check(xrGetInstanceProperties(x.instance, &ip), "xrGetInstanceProperties");
    say(std::string("runtime: ") + ip.runtimeName + " " + std::to_string(XR_VERSION_MAJOR(ip.runtimeVersion)) + "." +
        std::to_string(XR_VERSION_MINOR(ip.runtimeVersion)) + "." + std::to_string(XR_VERSION_PATCH(ip.runtimeVersion)) +
        (use_gl ? std::string(" (XR_KHR_opengl_enable, ") +
                      (binding_kind == GlBindingKind::kEgl ? "EGL binding)" : "Xlib binding)")
                : std::string(" (XR_MND_headless)")));

    XrSystemGetInfo sgi{XR_TYPE_SYSTEM_GET_INFO};
    sgi.formFactor = XR_FORM_FACTOR_HEAD_MOUNTED_DISPLAY;
    for (int attempt = 1;; ++attempt) {
      r = xrGetSystem(x.instance, &sgi, &x.system);
      if (r != XR_ERROR_FORM_FACTOR_UNAVAILABLE || attempt >= options_.session_attempts) break;
      say("no headset connected yet (XR_ERROR_FORM_FACTOR_UNAVAILABLE); retrying");
      std::this_thread::sleep_for(options_.retry_delay);
    }
    check(r, "xrGetSystem");

    // ---- OpenGL session: the requirements first (the spec's order), then our context.
    if (use_gl) {
      PFN_xrGetOpenGLGraphicsRequirementsKHR get_requirements = nullptr;
      check(xrGetInstanceProcAddr(x.instance, "xrGetOpenGLGraphicsRequirementsKHR",
                                  reinterpret_cast<PFN_xrVoidFunction*>(&get_requirements)),
            "xrGetInstanceProcAddr(xrGetOpenGLGraphicsRequirementsKHR)");
      XrGraphicsRequirementsOpenGLKHR req{XR_TYPE_GRAPHICS_REQUIREMENTS_OPENGL_KHR};
      check(get_requirements(x.instance, x.system, &req), "xrGetOpenGLGraphicsRequirementsKHR");
      try {
        x.gl = XrGlContext::create(binding_kind);
      } catch (const std::exception& e) {
        throw XrFailure{kExitGraphicsFailed, std::string("the OpenGL session cannot start: ") + e.what()};
      }
      const XrVersion have = XR_MAKE_VERSION(x.gl->version_major(), x.gl->version_minor(), 0);
      if (have < req.minApiVersionSupported) {
        throw XrFailure{kExitGraphicsFailed,
                        "the GL context (" + x.gl->renderer() + ") is older than the runtime's minimum GL " +
                            std::to_string(XR_VERSION_MAJOR(req.minApiVersionSupported)) + "." +
                            std::to_string(XR_VERSION_MINOR(req.minApiVersionSupported))};
      }
      result_.graphics = std::string("opengl (") + (binding_kind == GlBindingKind::kEgl ? "EGL" : "Xlib") + ", " +
                         x.gl->renderer() + ")";
    } else {
      result_.graphics = "headless";
    }
    say("graphics: " + result_.graphics);

    // ---- actions: right-hand aim pose, select, undo, haptic.
    x.right_hand = x.path("/user/hand/right");
    XrActionSetCreateInfo asci{XR_TYPE_ACTION_SET_CREATE_INFO};
    std::snprintf(asci.actionSetName, sizeof asci.actionSetName, "spacevla_selection");
    std::snprintf(asci.localizedActionSetName, sizeof asci.localizedActionSetName, "SpaceVLA anchor selection");
    check(xrCreateActionSet(x.instance, &asci, &x.action_set), "xrCreateActionSet");
    auto make_action = [&](const char* name, const char* localized, XrActionType type) {
      XrActionCreateInfo aci{XR_TYPE_ACTION_CREATE_INFO};
      std::snprintf(aci.actionName, sizeof aci.actionName, "%s", name);
      std::snprintf(aci.localizedActionName, sizeof aci.localizedActionName, "%s", localized);
      aci.actionType = type;
      aci.countSubactionPaths = 1;
      aci.subactionPaths = &x.right_hand;
      XrAction a = XR_NULL_HANDLE;
      check(xrCreateAction(x.action_set, &aci, &a), "xrCreateAction");
      return a;
    };
    x.aim = make_action("aim_pose", "Aim pose", XR_ACTION_TYPE_POSE_INPUT);
    x.select = make_action("select", "Select anchor", XR_ACTION_TYPE_BOOLEAN_INPUT);
    x.undo = make_action("undo", "Undo last anchor", XR_ACTION_TYPE_BOOLEAN_INPUT);
    x.haptic = make_action("haptic", "Haptic cue", XR_ACTION_TYPE_VIBRATION_OUTPUT);

    struct Profile {
      const char* path;
      const char* select;
      const char* undo;
    };
    const Profile profiles[] = {
        {"/interaction_profiles/khr/simple_controller", "/user/hand/right/input/select/click",
         "/user/hand/right/input/menu/click"},
        {"/interaction_profiles/oculus/touch_controller", "/user/hand/right/input/trigger/value",
         "/user/hand/right/input/b/click"},
        {"/interaction_profiles/valve/index_controller", "/user/hand/right/input/trigger/click",
         "/user/hand/right/input/b/click"},
        {"/interaction_profiles/htc/vive_controller", "/user/hand/right/input/trigger/click",
         "/user/hand/right/input/menu/click"},
    };
    for (const Profile& p : profiles) {
      const XrActionSuggestedBinding bindings[] = {
          {x.aim, x.path("/user/hand/right/input/aim/pose")},
          {x.select, x.path(p.select)},
          {x.undo, x.path(p.undo)},
          {x.haptic, x.path("/user/hand/right/output/haptic")},
      };
      XrInteractionProfileSuggestedBinding sb{XR_TYPE_INTERACTION_PROFILE_SUGGESTED_BINDING};
      sb.interactionProfile = x.path(p.path);
      sb.countSuggestedBindings = 4;
      sb.suggestedBindings = bindings;
      r = xrSuggestInteractionProfileBindings(x.instance, &sb);
      // A runtime that does not know a profile refuses it; the others still apply.
      if (XR_FAILED(r)) say(std::string("runtime refused bindings for ") + p.path + ": " + xr_result_name(r));
    }

    // ---- session, retried: a runtime may fail to create one (compositor not up yet, device busy).
    XrSessionCreateInfo sci{XR_TYPE_SESSION_CREATE_INFO};  // no graphics binding: XR_MND_headless
    sci.systemId = x.system;
    if (x.gl) sci.next = x.gl->binding();
    for (int attempt = 1;; ++attempt) {
      result_.session_attempts = attempt;
      r = xrCreateSession(x.instance, &sci, &x.session);
      if (XR_SUCCEEDED(r)) break;
      x.session = XR_NULL_HANDLE;
      if (attempt >= options_.session_attempts) {
        throw XrFailure{kExitSessionFailed, "xrCreateSession failed " + std::to_string(attempt) + " times (last: " +
                                                xr_result_name(r) + "); giving up"};
      }
      say("xrCreateSession failed (" + xr_result_name(r) + "), attempt " + std::to_string(attempt) + " of " +
              std::to_string(options_.session_attempts) + "; retrying in " +
              std::to_string(options_.retry_delay.count()) + " ms",
          Level::kError);
      std::this_thread::sleep_for(options_.retry_delay);
    }

    uint32_t nspaces = 0;
    check(xrEnumerateReferenceSpaces(x.session, 0, &nspaces, nullptr), "xrEnumerateReferenceSpaces");
    std::vector<XrReferenceSpaceType> spaces(nspaces);
    check(xrEnumerateReferenceSpaces(x.session, nspaces, &nspaces, spaces.data()), "xrEnumerateReferenceSpaces");
    XrReferenceSpaceCreateInfo rsci{XR_TYPE_REFERENCE_SPACE_CREATE_INFO};
    rsci.referenceSpaceType = XR_REFERENCE_SPACE_TYPE_STAGE;
    if (std::find(spaces.begin(), spaces.end(), XR_REFERENCE_SPACE_TYPE_STAGE) == spaces.end()) {
      say("the runtime has no STAGE space; using LOCAL (calibrate T_world_stage against it)", Level::kNotice);
      rsci.referenceSpaceType = XR_REFERENCE_SPACE_TYPE_LOCAL;
    }
    rsci.poseInReferenceSpace.orientation.w = 1.0f;
    check(xrCreateReferenceSpace(x.session, &rsci, &x.stage), "xrCreateReferenceSpace");
    XrActionSpaceCreateInfo aspci{XR_TYPE_ACTION_SPACE_CREATE_INFO};
    aspci.action = x.aim;
    aspci.subactionPath = x.right_hand;
    aspci.poseInActionSpace.orientation.w = 1.0f;
    check(xrCreateActionSpace(x.session, &aspci, &x.aim_space), "xrCreateActionSpace");
    XrSessionActionSetsAttachInfo attach{XR_TYPE_SESSION_ACTION_SETS_ATTACH_INFO};
    attach.countActionSets = 1;
    attach.actionSets = &x.action_set;
    check(xrAttachSessionActionSets(x.session, &attach), "xrAttachSessionActionSets");
    if (x.gl) make_swapchains();

    // ---- the loop: events, then a frame whenever the session runs.
    while (!x.done) {
      const bool had_event = poll_events();
      if (x.done) break;
      if (!x.running) {
        // Not running (IDLE / READY pending): wait for the runtime's next event.
        if (!had_event) std::this_thread::sleep_for(std::chrono::milliseconds(5));
        continue;
      }
      frame();
      if (options_.max_frames > 0 && result_.frames >= options_.max_frames && !x.exit_requested) {
        x.exit_requested = true;
        check(xrRequestExitSession(x.session), "xrRequestExitSession");
      }
    }
    say("session ended after " + std::to_string(result_.frames) + " frames; " +
        std::to_string(x.selection->made().size()) + " anchors placed");
  } catch (const XrFailure& f) {
    result_.exit_code = f.exit_code;
    say(f.message, Level::kError);
  } catch (const std::exception& e) {
    // A GL or MuJoCo failure inside the headset view (the OpenXR calls throw XrFailure).
    result_.exit_code = x.gl ? kExitGraphicsFailed : kExitXrError;
    say(std::string("the session ended on an error: ") + e.what(), Level::kError);
  }
  result_.anchors = x.selection->made();
  xr_.reset();  // destroys spaces, session, instance before the link goes
  return result_;
}

// Drains the event queue; true when there was at least one event.
bool XrClientApp::poll_events() {
  Xr& x = *xr_;
  bool any = false;
  while (true) {
    XrEventDataBuffer ev{XR_TYPE_EVENT_DATA_BUFFER};
    const XrResult r = xrPollEvent(x.instance, &ev);
    if (r == XR_EVENT_UNAVAILABLE) break;
    check(r, "xrPollEvent");
    any = true;
    switch (ev.type) {
      case XR_TYPE_EVENT_DATA_SESSION_STATE_CHANGED: {
        const auto& e = reinterpret_cast<const XrEventDataSessionStateChanged&>(ev);
        x.state = e.state;
        say(std::string("session state ") + state_name(e.state));
        if (e.state == XR_SESSION_STATE_READY) {
          XrSessionBeginInfo bi{XR_TYPE_SESSION_BEGIN_INFO};
          bi.primaryViewConfigurationType = XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO;
          check(xrBeginSession(x.session, &bi), "xrBeginSession");
          x.running = true;
        } else if (e.state == XR_SESSION_STATE_STOPPING) {
          check(xrEndSession(x.session), "xrEndSession");
          x.running = false;
        } else if (e.state == XR_SESSION_STATE_EXITING || e.state == XR_SESSION_STATE_LOSS_PENDING) {
          x.done = true;
        }
        break;
      }
      case XR_TYPE_EVENT_DATA_INSTANCE_LOSS_PENDING:
        say("the runtime is going away (instance loss pending); ending", Level::kError);
        x.done = true;
        break;
      case XR_TYPE_EVENT_DATA_INTERACTION_PROFILE_CHANGED: {
        XrInteractionProfileState ps{XR_TYPE_INTERACTION_PROFILE_STATE};
        check(xrGetCurrentInteractionProfile(x.session, x.right_hand, &ps), "xrGetCurrentInteractionProfile");
        std::string name = "none";
        if (ps.interactionProfile != XR_NULL_PATH) {
          char buf[XR_MAX_PATH_LENGTH];
          uint32_t n = 0;
          check(xrPathToString(x.instance, ps.interactionProfile, sizeof buf, &n, buf), "xrPathToString");
          name = buf;
        }
        say("right hand interaction profile: " + name);
        break;
      }
      default: break;
    }
  }
  return any;
}

void XrClientApp::frame() {
  Xr& x = *xr_;
  XrFrameWaitInfo wi{XR_TYPE_FRAME_WAIT_INFO};
  XrFrameState fs{XR_TYPE_FRAME_STATE};
  check(xrWaitFrame(x.session, &wi, &fs), "xrWaitFrame");
  XrFrameBeginInfo bi{XR_TYPE_FRAME_BEGIN_INFO};
  check(xrBeginFrame(x.session, &bi), "xrBeginFrame");
  FrameReport report;
  report.frame = result_.frames;
  report.display_time_ns = fs.predictedDisplayTime;
  report.focused = x.state == XR_SESSION_STATE_FOCUSED;
  // Focus away while the session keeps running (system menu, another app): the frames go on, input not.
  if (!report.focused && x.last_frame_focused && x.state == XR_SESSION_STATE_VISIBLE) {
    say("the headset took input focus away (system menu, another app): pointing paused", Level::kNotice);
  } else if (report.focused && !x.last_frame_focused) {
    say("input focus back: pointing resumed", Level::kNotice);
  }
  x.last_frame_focused = report.focused;
  if (report.focused) interact(fs.predictedDisplayTime, &report);
  report_watch_changes();
  XrFrameEndInfo ei{XR_TYPE_FRAME_END_INFO};
  ei.displayTime = fs.predictedDisplayTime;
  ei.environmentBlendMode = XR_ENVIRONMENT_BLEND_MODE_OPAQUE;
  ei.layerCount = 0;  // headless (or nothing to show this frame): nothing to compose
  const XrCompositionLayerBaseHeader* layer = reinterpret_cast<const XrCompositionLayerBaseHeader*>(&x.layer);
  if (x.gl && fs.shouldRender && render_views(fs.predictedDisplayTime, &report)) {
    ei.layerCount = 1;
    ei.layers = &layer;
  }
  check(xrEndFrame(x.session, &ei), "xrEndFrame");
  ++result_.frames;
  if (report.rendered) ++result_.frames_rendered;
  report.tracked = x.tracked;
  report.server_available = x.server_up;
  report.hit = x.hit;
  if (on_frame) on_frame(report);
}

// One GL swapchain per eye at the runtime's recommended size, and the view of the server's scene.
void XrClientApp::make_swapchains() {
  Xr& x = *xr_;
  uint32_t n = 0;
  check(xrEnumerateViewConfigurationViews(x.instance, x.system, XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO, 0, &n,
                                          nullptr),
        "xrEnumerateViewConfigurationViews");
  if (n != 2) throw XrFailure{kExitXrError, "the stereo view configuration has " + std::to_string(n) + " views, not 2"};
  std::vector<XrViewConfigurationView> views(n, XrViewConfigurationView{XR_TYPE_VIEW_CONFIGURATION_VIEW});
  check(xrEnumerateViewConfigurationViews(x.instance, x.system, XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO, n, &n,
                                          views.data()),
        "xrEnumerateViewConfigurationViews");
  uint32_t nf = 0;
  check(xrEnumerateSwapchainFormats(x.session, 0, &nf, nullptr), "xrEnumerateSwapchainFormats");
  std::vector<int64_t> formats(nf);
  check(xrEnumerateSwapchainFormats(x.session, nf, &nf, formats.data()), "xrEnumerateSwapchainFormats");
  // MuJoCo's pixels are display-ready (sRGB-encoded): SRGB8_ALPHA8 stores them as they are and tells
  // the compositor so; RGBA8 is the fallback.
  constexpr int64_t kSrgb8Alpha8 = 0x8C43, kRgba8 = 0x8058;
  int64_t format = 0;
  for (int64_t want : {kSrgb8Alpha8, kRgba8}) {
    if (!format && std::find(formats.begin(), formats.end(), want) != formats.end()) format = want;
  }
  if (!format) throw XrFailure{kExitGraphicsFailed, "the runtime offers neither GL_SRGB8_ALPHA8 nor GL_RGBA8 swapchains"};
  for (int i = 0; i < 2; ++i) {
    Xr::Eye& e = x.eyes[i];
    e.width = static_cast<int32_t>(views[i].recommendedImageRectWidth);
    e.height = static_cast<int32_t>(views[i].recommendedImageRectHeight);
    XrSwapchainCreateInfo ci{XR_TYPE_SWAPCHAIN_CREATE_INFO};
    ci.usageFlags = XR_SWAPCHAIN_USAGE_COLOR_ATTACHMENT_BIT | XR_SWAPCHAIN_USAGE_TRANSFER_DST_BIT;
    ci.format = format;
    ci.sampleCount = 1;
    ci.width = static_cast<uint32_t>(e.width);
    ci.height = static_cast<uint32_t>(e.height);
    ci.faceCount = 1;
    ci.arraySize = 1;
    ci.mipCount = 1;
    check(xrCreateSwapchain(x.session, &ci, &e.swapchain), "xrCreateSwapchain");
    uint32_t ni = 0;
    check(xrEnumerateSwapchainImages(e.swapchain, 0, &ni, nullptr), "xrEnumerateSwapchainImages");
    std::vector<XrSwapchainImageOpenGLKHR> images(ni, XrSwapchainImageOpenGLKHR{XR_TYPE_SWAPCHAIN_IMAGE_OPENGL_KHR});
    check(xrEnumerateSwapchainImages(e.swapchain, ni, &ni, reinterpret_cast<XrSwapchainImageBaseHeader*>(images.data())),
          "xrEnumerateSwapchainImages");
    for (const auto& im : images) e.images.push_back(im.image);
  }
  if (x.eyes[0].width != x.eyes[1].width || x.eyes[0].height != x.eyes[1].height) {
    throw XrFailure{kExitGraphicsFailed, "the two eyes' recommended sizes differ; this view renders both at one size"};
  }

  // Calibration mode needs no anchor server: the headset shows nothing but the runtime's own view then.
  if (!options_.calibration_points_world.empty()) return;
  // The scene as the anchor server holds it (retried per frame while the server is away).
  v1::Scene scene;
  const grpc::Status s = link_->get_scene(&scene);
  if (!s.ok()) {
    say("the headset view waits for the anchor server (" + status_code_name(s.error_code()) + ")", Level::kError);
    return;
  }
  build_view(scene);
}

void XrClientApp::build_view(const v1::Scene& scene) {
  Xr& x = *xr_;
  SceneViewOptions vo;
  vo.assets_dir = options_.assets_dir.empty() ? std::string(SPACEVLA_ASSETS_DIR) : options_.assets_dir;
  vo.width = x.eyes[0].width;
  vo.height = x.eyes[0].height;
  vo.shadows = options_.eye_shadows;
  vo.floor_z = (options_.T_world_stage * Eigen::Vector3d::Zero()).z();
  x.gl->release();  // the view's renderer makes its own (EGL) context current; one API at a time per thread
  try {
    x.view = std::make_unique<SceneView>(scene, vo);
  } catch (const std::exception& e) {
    x.gl->make_current();
    throw XrFailure{kExitGraphicsFailed, e.what()};
  }
  const std::string renderer = x.view->gl_renderer();  // binds the view's context: before ours again
  x.gl->make_current();
  std::string objects;
  for (const std::string& id : x.view->shown()) objects += (objects.empty() ? "" : ", ") + id;
  say("headset view: " + std::to_string(x.eyes[0].width) + "x" + std::to_string(x.eyes[0].height) +
      " per eye, scene '" + scene.scene_id() + "' (" + objects + (x.view->robot_shown() ? ", the UR3" : "") +
      "), rendered by " + renderer);
  for (const std::string& id : x.view->skipped()) {
    say("headset view: object '" + id + "' is an uploaded mesh the server does not send back; not shown",
        Level::kNotice);
  }
}

// Renders both eyes into their swapchains and fills the projection layer; false when there is nothing
// to show (views not located yet, no view of the scene yet).
bool XrClientApp::render_views(int64_t display_time, FrameReport* report) {
  Xr& x = *xr_;
  if (!x.view) {
    if (!x.server_up || !options_.calibration_points_world.empty()) return false;
    v1::Scene scene;
    if (!link_->get_scene(&scene).ok()) return false;
    build_view(scene);
  }
  const auto t_start = std::chrono::steady_clock::now();
  XrViewLocateInfo li{XR_TYPE_VIEW_LOCATE_INFO};
  li.viewConfigurationType = XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO;
  li.displayTime = display_time;
  li.space = x.stage;
  XrViewState vs{XR_TYPE_VIEW_STATE};
  XrView views[2] = {{XR_TYPE_VIEW}, {XR_TYPE_VIEW}};
  uint32_t n = 0;
  check(xrLocateViews(x.session, &li, &vs, 2, &n, views), "xrLocateViews");
  const XrViewStateFlags need = XR_VIEW_STATE_ORIENTATION_VALID_BIT | XR_VIEW_STATE_POSITION_VALID_BIT;
  if ((vs.viewStateFlags & need) != need || n != 2) return false;

  // What the user sees besides the scene: the ray while tracked, and every anchor of the scene.
  ViewOverlay overlay;
  overlay.ray = x.tracked && report->focused;
  overlay.ray_origin_world = x.origin_world;
  overlay.ray_direction_world = x.direction_world;
  if (x.hit) overlay.hit_world = x.hit->p_world;
  std::map<std::string, v1::Anchor> anchors = link_->watched();
  for (const v1::Anchor& a : x.selection->made()) anchors.emplace(a.anchor_id(), a);  // before the watch reports it
  for (const auto& [id, a] : anchors) {
    overlay.anchors.push_back({a.kind(), Eigen::Vector3d(a.p_world().x(), a.p_world().y(), a.p_world().z()), a.radius_m()});
  }

  for (int i = 0; i < 2; ++i) {
    Xr::Eye& e = x.eyes[i];
    Eigen::Isometry3d T_stage_view = Eigen::Isometry3d::Identity();
    const XrPosef& p = views[i].pose;
    T_stage_view.linear() =
        Eigen::Quaterniond(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z).normalized().toRotationMatrix();
    T_stage_view.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
    projection::Isometry3d T_world_eye;
    projection::Intrinsics K;
    eye_camera(options_.T_world_stage, T_stage_view, views[i].fov.angleLeft, views[i].fov.angleRight,
               views[i].fov.angleUp, views[i].fov.angleDown, e.width, e.height, &T_world_eye, &K);
    x.gl->release();
    const cv::Mat3b& rgb = x.view->render(T_world_eye, K, overlay);
    x.gl->make_current();
    uint32_t index = 0;
    check(xrAcquireSwapchainImage(e.swapchain, nullptr, &index), "xrAcquireSwapchainImage");
    XrSwapchainImageWaitInfo wi{XR_TYPE_SWAPCHAIN_IMAGE_WAIT_INFO};
    wi.timeout = XR_INFINITE_DURATION;
    check(xrWaitSwapchainImage(e.swapchain, &wi), "xrWaitSwapchainImage");
    upload_rgb_top_down(e.images[index], rgb, &x.upload_scratch);
    check(xrReleaseSwapchainImage(e.swapchain, nullptr), "xrReleaseSwapchainImage");
    XrCompositionLayerProjectionView& pv = x.projection_views[i];
    pv = XrCompositionLayerProjectionView{XR_TYPE_COMPOSITION_LAYER_PROJECTION_VIEW};
    pv.pose = views[i].pose;
    pv.fov = views[i].fov;
    pv.subImage.swapchain = e.swapchain;
    pv.subImage.imageRect = {{0, 0}, {e.width, e.height}};
    pv.subImage.imageArrayIndex = 0;
  }
  x.layer = XrCompositionLayerProjection{XR_TYPE_COMPOSITION_LAYER_PROJECTION};
  x.layer.space = x.stage;
  x.layer.viewCount = 2;
  x.layer.views = x.projection_views.data();
  report->rendered = true;
  report->render_eyes_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t_start).count();
  return true;
}

void XrClientApp::pulse(double amplitude, int64_t duration_ns) {
  Xr& x = *xr_;
  XrHapticVibration v{XR_TYPE_HAPTIC_VIBRATION};
  v.amplitude = static_cast<float>(amplitude);
  v.duration = duration_ns;
  v.frequency = XR_FREQUENCY_UNSPECIFIED;
  XrHapticActionInfo hi{XR_TYPE_HAPTIC_ACTION_INFO};
  hi.action = x.haptic;
  hi.subactionPath = x.right_hand;
  const XrResult r = xrApplyHapticFeedback(x.session, &hi, reinterpret_cast<const XrHapticBaseHeader*>(&v));
  check(r, "xrApplyHapticFeedback");
  if (r == XR_SUCCESS) ++result_.haptic_pulses;
}

void XrClientApp::interact(int64_t display_time, FrameReport* report) {
  Xr& x = *xr_;
  XrActiveActionSet active{x.action_set, XR_NULL_PATH};
  XrActionsSyncInfo si{XR_TYPE_ACTIONS_SYNC_INFO};
  si.countActiveActionSets = 1;
  si.activeActionSets = &active;
  const XrResult synced = xrSyncActions(x.session, &si);
  check(synced, "xrSyncActions");
  // The runtime took focus away before we saw the state change (it is in the event queue): no input.
  if (synced == XR_SESSION_NOT_FOCUSED) return;

  const auto t_start = std::chrono::steady_clock::now();
  XrSpaceLocation loc{XR_TYPE_SPACE_LOCATION};
  check(xrLocateSpace(x.aim_space, x.stage, display_time, &loc), "xrLocateSpace");
  const XrSpaceLocationFlags need = XR_SPACE_LOCATION_POSITION_VALID_BIT | XR_SPACE_LOCATION_ORIENTATION_VALID_BIT;
  const bool tracked = (loc.locationFlags & need) == need;
  if (!tracked) {
    if (x.tracked) {
      char flags[32];
      std::snprintf(flags, sizeof flags, "0x%llx", static_cast<unsigned long long>(loc.locationFlags));
      say(std::string("controller tracking lost (aim pose flags ") + flags +
          "): pointing paused until it comes back", Level::kError);
    }
    x.tracked = false;
    x.hit.reset();
    x.selection->update_hover(std::nullopt);
  } else {
    if (!x.tracked) say("controller tracking back", Level::kNotice);
    x.tracked = true;
    const XrPosef& p = loc.pose;
    const Eigen::Quaterniond q_stage_aim(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z);
    const Eigen::Vector3d origin_stage(p.position.x, p.position.y, p.position.z);
    // The aim pose points along its -z axis (OpenXR's aim pose convention).
    const Eigen::Vector3d dir_stage = q_stage_aim.normalized() * Eigen::Vector3d(0, 0, -1);
    x.origin_stage = origin_stage;
    x.origin_world = options_.T_world_stage * origin_stage;
    x.direction_world = options_.T_world_stage.linear() * dir_stage;
    report->locate_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t_start).count();
    std::optional<RayHit> hit;
    // Calibration mode needs no anchor server: the touched positions are all it records.
    const grpc::Status s = options_.calibration_points_world.empty()
                               ? link_->raycast(x.origin_world, x.direction_world, &hit)
                               : grpc::Status::OK;
    report->raycast_done = true;
    report->locate_raycast_us =
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t_start).count();
    if (!s.ok()) {
      if (x.server_up) {
        say("anchor server at " + options_.link.address + " unavailable (" + status_code_name(s.error_code()) + ": " +
                s.error_message() + "); retrying every frame, selects are refused meanwhile",
            Level::kError);
      }
      x.server_up = false;
      x.hit.reset();
    } else {
      if (!x.server_up) say("anchor server at " + options_.link.address + " is back", Level::kNotice);
      x.server_up = true;
      x.hit = hit;
      if (x.selection->update_hover(hit)) {
        say("ray on '" + hit->object_id + "' at world " + fmt3(hit->p_world));
        pulse(0.3, 20'000'000);
      }
    }
  }
  report->origin_world = x.origin_world;
  report->direction_world = x.direction_world;

  auto pressed = [&](XrAction action) {
    XrActionStateGetInfo gi{XR_TYPE_ACTION_STATE_GET_INFO};
    gi.action = action;
    gi.subactionPath = x.right_hand;
    XrActionStateBoolean st{XR_TYPE_ACTION_STATE_BOOLEAN};
    check(xrGetActionStateBoolean(x.session, &gi, &st), "xrGetActionStateBoolean");
    return st.isActive && st.changedSinceLastSync && st.currentState;
  };

  const bool calibrating = !options_.calibration_points_world.empty();
  if (calibrating) {
    if (pressed(x.select)) {
      if (x.tracked) {
        calibrate_select(x.origin_stage);
      } else {
        say("calibration point ignored: the controller is not tracked", Level::kError);
      }
    }
    return;
  }
  if (pressed(x.select)) {
    if (!x.tracked) {
      say("select ignored: the controller is not tracked", Level::kError);
    } else if (!x.server_up) {
      say("select ignored: the anchor server is unavailable (reconnecting)", Level::kError);
    } else {
      const Selection::Decision d = x.selection->on_select(x.hit);
      if (!d.create) {
        say("select: " + d.message, Level::kError);
      } else {
        v1::Anchor anchor;
        const double radius_m =
            d.kind == v1::PLACE && options_.place_radius_m > 0.0 ? options_.place_radius_m : options_.radius_m;
        const grpc::Status s =
            link_->create_anchor(d.kind, x.origin_world, x.direction_world, radius_m, options_.author, &anchor);
        if (s.ok()) {
          x.selection->made(anchor);
          x.own_ids.insert(anchor.anchor_id());
          const auto& t = anchor.t_parent_anchor().translation();
          say(std::string(kind_name(d.kind)) + " anchor " + anchor.anchor_id() + " on '" + anchor.parent_object_id() +
                  "' at " + fmt3({t.x(), t.y(), t.z()}) + " in its frame",
              Level::kNotice);
          pulse(0.8, 60'000'000);
        } else {
          if (is_transport_failure(s)) x.server_up = false;
          say("CreateAnchor failed (" + status_code_name(s.error_code()) + ": " + s.error_message() +
                  "); select again",
              Level::kError);
        }
      }
    }
  }
  if (pressed(x.undo)) {
    const v1::Anchor* last = x.selection->undo_target();
    if (!last) {
      say("undo: no anchor to remove", Level::kError);
    } else {
      const std::string id = last->anchor_id();
      const std::string kind = kind_name(last->kind());
      const grpc::Status s = link_->delete_anchor(id);
      if (s.ok() || s.error_code() == grpc::NOT_FOUND) {
        x.selection->undone();
        say("undo: removed the " + kind + " anchor " + id, Level::kNotice);
      } else {
        if (is_transport_failure(s)) x.server_up = false;
        say("undo failed (" + status_code_name(s.error_code()) + ": " + s.error_message() + "); the " + kind +
                " anchor stays, undo again",
            Level::kError);
      }
    }
  }
}

void XrClientApp::calibrate_select(const Eigen::Vector3d& p_stage) {
  Xr& x = *xr_;
  const auto& world = options_.calibration_points_world;
  if (x.calibration_stage.size() >= world.size()) return;
  x.calibration_stage.push_back(p_stage);
  const size_t k = x.calibration_stage.size();
  say("calibration point " + std::to_string(k) + " of " + std::to_string(world.size()) + " at stage " + fmt3(p_stage) +
          " (world " + fmt3(world[k - 1]) + ")" +
          (k < world.size() ? "; now touch world " + fmt3(world[k]) : std::string()),
      Level::kNotice);
  pulse(0.8, 60'000'000);
  if (k < world.size()) return;
  try {
    const PointCalibration c = solve_point_calibration(x.calibration_stage, world);
    result_.calibration = c;
    if (!options_.calibration_out.empty()) write_T_world_stage(options_.calibration_out, c.T_world_stage);
    char buf[160];
    std::snprintf(buf, sizeof buf, "calibration solved: RMS residual %.2f mm, max %.2f mm", c.rms_residual_m * 1e3,
                  c.max_residual_m * 1e3);
    say(std::string(buf) + (options_.calibration_out.empty() ? "" : "; written to " + options_.calibration_out),
        Level::kNotice);
  } catch (const CalibrationError& e) {
    say(std::string(e.what()) + "; calibration not written", Level::kError);
  }
  if (!x.exit_requested) {
    x.exit_requested = true;
    check(xrRequestExitSession(x.session), "xrRequestExitSession");
  }
}

void XrClientApp::report_watch_changes() {
  Xr& x = *xr_;
  for (const WatchedChange& c : link_->take_changes()) {
    if (x.own_ids.count(c.anchor.anchor_id())) continue;  // ours: already said
    switch (c.type) {
      case WatchedChange::kAppeared:
        say(std::string("anchor ") + c.anchor.anchor_id() + " (" + kind_name(c.anchor.kind()) + " on '" +
            (c.anchor.parent_object_id().empty() ? "world" : c.anchor.parent_object_id()) + "', by " +
            c.anchor.author() + ") shown at world " + fmt3({c.anchor.p_world().x(), c.anchor.p_world().y(),
                                                             c.anchor.p_world().z()}),
            Level::kNotice);
        break;
      case WatchedChange::kRemoved: say("anchor " + c.anchor.anchor_id() + " removed", Level::kNotice); break;
      case WatchedChange::kChanged: say("anchor " + c.anchor.anchor_id() + " changed"); break;
      case WatchedChange::kStage: say("scene stage changed"); break;
    }
  }
}

}  // namespace spacevla::xr_client
