// sim_headset: a small OpenXR 1.0 runtime that simulates a stereo headset with one right-hand
// controller, driven by a recorded trace (trace.hpp). The OpenXR loader finds it through its
// manifest (XR_RUNTIME_JSON) and negotiates through xrNegotiateLoaderRuntimeInterface, the only
// exported symbol; every other entry point is reached through xrGetInstanceProcAddr.
//
// It offers XR_MND_headless (sessions without a graphics binding; no swapchain formats),
// XR_KHR_opengl_enable with the Xlib (GLX) binding and XR_MNDX_egl_enable with the EGL binding
// (sessions that submit projection layers from GL swapchains, which it can save as PNGs: what the
// headset showed), and XR_EXT_conformance_automation (tests inject the right controller's buttons and
// pose instead of the trace's once they set the device active). Handles are
// opaque ids looked up in per-type tables, so a stale or forged handle is XR_ERROR_HANDLE_INVALID,
// never a crash; structure types are checked on every input and output struct.
//
// Options, read from the environment at xrCreateInstance (they are the headset's "hardware"):
//   SIM_HEADSET_TRACE=file            input trace (missing: the headset at rest, no end)
//   SIM_HEADSET_REALTIME=1            pace xrWaitFrame at 90 Hz on the monotonic clock (default: as fast
//                                     as the application goes, display time advancing 1/90 s per frame)
//   SIM_HEADSET_FAIL_CREATE_SESSION=N the first N xrCreateSession calls fail (XR_ERROR_RUNTIME_FAILURE)
//   SIM_HEADSET_HAPTICS_LOG=file      every applied haptic pulse appended as one JSON line
//   SIM_HEADSET_PROFILE=path          the controller's interaction profile (default khr/simple_controller)
//   SIM_HEADSET_NO_HEADLESS=1         do not offer XR_MND_headless (a runtime that needs graphics)
//   SIM_HEADSET_UNFOCUSED=t0,t1       the session loses input focus from trace time t0 to t1 (seconds), as
//                                     when the user opens the system menu: FOCUSED -> VISIBLE -> FOCUSED
//   SIM_HEADSET_EYE_SIZE=WxH          recommended per-eye image size (default 1024x1024; fov 90 x 90 deg)
//   SIM_HEADSET_CAPTURE_DIR=dir       save submitted frames there: one PNG, left eye | right eye, per
//                                     captured frame, and a line in dir/captures.jsonl (graphics sessions)
//   SIM_HEADSET_CAPTURE=select|all    which frames: those in which the trace's select goes down (default;
//                                     the application shows the ray, the hit and the anchor it placed),
//                                     or every frame
#define XR_NO_PROTOTYPES 1
#include <openxr/openxr.h>
#include <openxr/openxr_reflection.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cerrno>
#include <cstring>
#include <deque>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#define XR_USE_GRAPHICS_API_OPENGL 1  // the GL swapchain structs only: no GL or window-system header
#include <openxr/openxr_platform.h>

#include <sys/stat.h>

#include "gl_binding.hpp"
#include "loader_negotiation.hpp"
#include "profiles.hpp"
#include "trace.hpp"

#define SIM_EXPORT __attribute__((visibility("default")))

namespace spacevla::sim_headset {
namespace {

constexpr XrSystemId kSystemId = 1;
constexpr XrTime kPeriodNs = 11'111'111;  // 90 Hz
constexpr XrTime kDeterministicEpochNs = 1'000'000'000;
constexpr uint32_t kDefaultEyeSide = 1024;
constexpr uint32_t kMaxImageSide = 4096;
constexpr uint32_t kSwapchainImages = 3;
const char* const kEglEnableExtension = "XR_MNDX_egl_enable";  // its macros need EGL headers
constexpr double kHalfIpdM = 0.032;
constexpr float kHalfFovRad = 0.785398f;
const char* const kRuntimeName = "SpaceVLA sim_headset";

// ---- options --------------------------------------------------------------------------------------

std::string env_or(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return (v && *v) ? std::string(v) : fallback;
}

struct Options {
  std::string trace_path;
  bool realtime = false;
  int fail_create_session = 0;
  std::string haptics_log;
  std::string profile = "/interaction_profiles/khr/simple_controller";
  bool offer_headless = true;
  double unfocused_from_s = -1.0, unfocused_until_s = -1.0;
  uint32_t eye_width = kDefaultEyeSide, eye_height = kDefaultEyeSide;
  bool eye_size_ok = true;
  std::string capture_dir;
  std::string capture = "select";

  static Options from_env() {
    Options o;
    o.trace_path = env_or("SIM_HEADSET_TRACE", "");
    o.realtime = env_or("SIM_HEADSET_REALTIME", "0") == "1";
    o.fail_create_session = std::atoi(env_or("SIM_HEADSET_FAIL_CREATE_SESSION", "0").c_str());
    o.haptics_log = env_or("SIM_HEADSET_HAPTICS_LOG", "");
    o.profile = env_or("SIM_HEADSET_PROFILE", o.profile);
    o.offer_headless = env_or("SIM_HEADSET_NO_HEADLESS", "0") != "1";
    const std::string unfocused = env_or("SIM_HEADSET_UNFOCUSED", "");
    if (!unfocused.empty() &&
        std::sscanf(unfocused.c_str(), "%lf,%lf", &o.unfocused_from_s, &o.unfocused_until_s) != 2) {
      o.unfocused_from_s = o.unfocused_until_s = -2.0;  // reported at xrCreateInstance
    }
    const std::string eye = env_or("SIM_HEADSET_EYE_SIZE", "");
    if (!eye.empty()) {
      unsigned w = 0, h = 0;
      char extra = 0;
      o.eye_size_ok = std::sscanf(eye.c_str(), "%ux%u%c", &w, &h, &extra) == 2 && w >= 16 && h >= 16 &&
                      w <= kMaxImageSide && h <= kMaxImageSide;
      if (o.eye_size_ok) o.eye_width = w, o.eye_height = h;
    }
    o.capture_dir = env_or("SIM_HEADSET_CAPTURE_DIR", "");
    o.capture = env_or("SIM_HEADSET_CAPTURE", o.capture);
    return o;
  }
};

void log_error(const std::string& message) { std::fprintf(stderr, "sim_headset: %s\n", message.c_str()); }

// ---- objects ----------------------------------------------------------------------------------------

struct InputState {
  bool active = false;
  float value = 0.0f;
  float previous = 0.0f;
  bool changed = false;
  XrTime last_change = 0;
};

struct ActionSetObj {
  uint64_t instance = 0;
  std::string name, localized;
  uint32_t priority = 0;
  uint64_t attached_session = 0;  // 0 until xrAttachSessionActionSets
};

struct ActionObj {
  uint64_t instance = 0, action_set = 0;
  std::string name, localized;
  XrActionType type = XR_ACTION_TYPE_BOOLEAN_INPUT;
  std::vector<XrPath> subaction_paths;
  std::vector<std::string> bound_sources;  // set at attach from the device profile's suggestions
  std::map<XrPath, InputState> state;      // per subaction path; XR_NULL_PATH = all
};

struct SpaceObj {
  uint64_t session = 0;
  bool is_action = false;
  XrReferenceSpaceType reference = XR_REFERENCE_SPACE_TYPE_STAGE;
  uint64_t action = 0;
  XrPath subaction = XR_NULL_PATH;
  Eigen::Isometry3d T_base_space = Eigen::Isometry3d::Identity();  // pose in the reference / action frame
};

// XR_EXT_conformance_automation: injected input of the right controller, used instead of the trace's
// while `active`.
struct Automation {
  bool active = false;
  std::map<std::string, float> values;                                 // input source path -> value
  std::map<std::string, std::pair<uint64_t, Eigen::Isometry3d>> poses;  // pose source -> (space, pose in it)
};

// A GL swapchain: textures made in the application's context, the spec's acquire -> wait -> release cycle.
struct SwapchainObj {
  uint64_t session = 0;
  int64_t format = 0;
  uint32_t width = 0, height = 0;
  std::vector<uint32_t> textures;
  std::deque<uint32_t> acquired;   // acquired, in order; the front one is waited / released next
  bool front_waited = false;
  uint32_t next_index = 0;
  int64_t last_released = -1;      // the image a layer refers to
};

struct SessionObj {
  uint64_t instance = 0;
  std::unique_ptr<GlBinding> gl;  // null: headless
  Automation automation;
  XrSessionState state = XR_SESSION_STATE_UNKNOWN;
  bool running = false;
  bool exit_requested = false;
  bool attached = false;
  std::vector<uint64_t> attached_sets;
  XrPath current_profile = XR_NULL_PATH;
  // Frame loop.
  int64_t frames_waited = 0;
  bool frame_waited = false, frame_begun = false;
  XrTime t0 = 0;              // display time of trace time 0
  XrTime last_display = 0;    // the latest predicted display time
  std::chrono::steady_clock::time_point wall_t0;
  // What the headset showed (SIM_HEADSET_CAPTURE_DIR).
  bool select_was_down = false;
  int64_t frames_ended = 0, captures = 0;
};

struct HapticRecord {
  XrTime time;
  std::string action, output;
  XrDuration duration;
  float frequency, amplitude;
};

struct InstanceObj {
  Options options;
  Trace trace = Trace::at_rest();
  bool headless = false;
  bool automation = false;  // XR_EXT_conformance_automation enabled
  bool opengl = false;      // XR_KHR_opengl_enable enabled
  bool egl = false;         // XR_MNDX_egl_enable enabled (with XR_KHR_opengl_enable)
  bool gl_requirements_queried = false;
  bool system_queried = false;
  int session_failures_left = 0;
  uint64_t session = 0;
  std::deque<XrEventDataBuffer> events;
  std::map<std::string, std::vector<std::pair<uint64_t, std::string>>> suggested;  // profile -> (action, path)
  std::vector<std::string> paths{""};  // XrPath n -> string (0 is XR_NULL_PATH)
  std::unordered_map<std::string, XrPath> path_ids;
  std::vector<HapticRecord> haptics;
  Eigen::Isometry3d T_stage_local = Eigen::Isometry3d::Identity();
};

std::mutex g_mutex;  // one lock around the whole runtime: OpenXR calls are short
uint64_t g_next_id = 1;
std::map<uint64_t, std::unique_ptr<InstanceObj>> g_instances;
std::map<uint64_t, std::unique_ptr<SessionObj>> g_sessions;
std::map<uint64_t, std::unique_ptr<SpaceObj>> g_spaces;
std::map<uint64_t, std::unique_ptr<ActionSetObj>> g_action_sets;
std::map<uint64_t, std::unique_ptr<ActionObj>> g_actions;
std::map<uint64_t, std::unique_ptr<SwapchainObj>> g_swapchains;

template <typename H>
uint64_t id_of(H handle) {
  return static_cast<uint64_t>(reinterpret_cast<uintptr_t>(handle));
}
template <typename H>
H handle_of(uint64_t id) {
  return reinterpret_cast<H>(static_cast<uintptr_t>(id));
}
template <typename T, typename H>
T* lookup(std::map<uint64_t, std::unique_ptr<T>>& table, H handle) {
  auto it = table.find(id_of(handle));
  return it == table.end() ? nullptr : it->second.get();
}

#define CHECK_TYPE(ptr, expected)                                   \
  do {                                                              \
    if ((ptr) == nullptr) return XR_ERROR_VALIDATION_FAILURE;       \
    if ((ptr)->type != (expected)) return XR_ERROR_VALIDATION_FAILURE; \
  } while (0)

// A fixed-size name field must hold a NUL within its size.
bool bounded(const char* s, size_t size) { return std::memchr(s, '\0', size) != nullptr; }

template <typename T>
XrResult two_call(uint32_t capacity, uint32_t* count, T* out, const std::vector<T>& values) {
  if (count == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  *count = static_cast<uint32_t>(values.size());
  if (capacity == 0) return XR_SUCCESS;
  if (capacity < values.size()) return XR_ERROR_SIZE_INSUFFICIENT;
  if (out == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  std::copy(values.begin(), values.end(), out);
  return XR_SUCCESS;
}

XrResult two_call_string(uint32_t capacity, uint32_t* count, char* out, const std::string& s) {
  std::vector<char> chars(s.begin(), s.end());
  chars.push_back('\0');
  return two_call(capacity, count, out, chars);
}

// ---- poses and time ---------------------------------------------------------------------------------

Eigen::Isometry3d from_xr(const XrPosef& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z)
                   .normalized()
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  return T;
}

XrPosef to_xr(const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q(T.rotation());
  XrPosef p;
  p.orientation = {static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z()),
                   static_cast<float>(q.w())};
  p.position = {static_cast<float>(T.translation().x()), static_cast<float>(T.translation().y()),
                static_cast<float>(T.translation().z())};
  return p;
}

bool pose_valid(const XrPosef& p) {
  const double n = std::sqrt(double(p.orientation.x) * p.orientation.x + double(p.orientation.y) * p.orientation.y +
                             double(p.orientation.z) * p.orientation.z + double(p.orientation.w) * p.orientation.w);
  return std::abs(n - 1.0) < 0.01 && std::isfinite(p.position.x) && std::isfinite(p.position.y) &&
         std::isfinite(p.position.z);
}

double trace_time_s(const SessionObj& s, XrTime t) {
  if (s.t0 == 0) return 0.0;
  return static_cast<double>(t - s.t0) * 1e-9;
}

XrTime now_time(const SessionObj& s) { return s.last_display != 0 ? s.last_display : (s.t0 != 0 ? s.t0 : 1); }

// ---- events and session state -------------------------------------------------------------------------

template <typename E>
void push_event(InstanceObj& inst, const E& e) {
  XrEventDataBuffer buf{};
  static_assert(sizeof(E) <= sizeof(XrEventDataBuffer), "event fits the buffer");
  std::memcpy(&buf, &e, sizeof(E));
  inst.events.push_back(buf);
}

void set_state(InstanceObj& inst, uint64_t session_id, SessionObj& s, XrSessionState state, XrTime time) {
  s.state = state;
  XrEventDataSessionStateChanged e{XR_TYPE_EVENT_DATA_SESSION_STATE_CHANGED};
  e.session = handle_of<XrSession>(session_id);
  e.state = state;
  e.time = time;
  push_event(inst, e);
}

// FOCUSED/VISIBLE/SYNCHRONIZED -> STOPPING, through every state in between (spec's order).
void begin_stopping(InstanceObj& inst, uint64_t session_id, SessionObj& s, XrTime time) {
  if (s.state == XR_SESSION_STATE_FOCUSED) set_state(inst, session_id, s, XR_SESSION_STATE_VISIBLE, time);
  if (s.state == XR_SESSION_STATE_VISIBLE) set_state(inst, session_id, s, XR_SESSION_STATE_SYNCHRONIZED, time);
  if (s.state == XR_SESSION_STATE_SYNCHRONIZED) set_state(inst, session_id, s, XR_SESSION_STATE_STOPPING, time);
}

// ---- paths --------------------------------------------------------------------------------------------

XrPath intern(InstanceObj& inst, const std::string& s) {
  auto it = inst.path_ids.find(s);
  if (it != inst.path_ids.end()) return it->second;
  const XrPath id = inst.paths.size();
  inst.paths.push_back(s);
  inst.path_ids.emplace(s, id);
  return id;
}
const std::string* path_string(const InstanceObj& inst, XrPath p) {
  if (p == XR_NULL_PATH || p >= inst.paths.size()) return nullptr;
  return &inst.paths[p];
}
bool top_level_user_path(const std::string& p) {
  return p == "/user/hand/left" || p == "/user/hand/right" || p == "/user/head" || p == "/user/gamepad";
}

// ---- input ----------------------------------------------------------------------------------------------

// The value of one bound source at trace sample `s` (1 / 0 for buttons), or the injected one.
float source_value(const SessionObj& session, const std::string& source, const TraceSample& s) {
  if (session.automation.active && source.rfind("/user/hand/right/", 0) == 0) {
    const auto it = session.automation.values.find(source);
    return it == session.automation.values.end() ? 0.0f : it->second;
  }
  switch (source_kind(source)) {
    case SourceKind::kSelect: return s.select ? 1.0f : 0.0f;
    case SourceKind::kUndo: return s.undo ? 1.0f : 0.0f;
    default: return 0.0f;
  }
}

bool source_under(const std::string& source, const std::string* subaction) {
  return subaction == nullptr || source.rfind(*subaction + "/", 0) == 0;
}

bool action_set_active(const SessionObj& s, const ActionObj& a, const std::vector<uint64_t>& active_sets) {
  return std::find(active_sets.begin(), active_sets.end(), a.action_set) != active_sets.end() && s.running;
}

// T_stage_space at `time` for an action (pose) space; false when not tracked or not active.
bool locate_in_stage(const InstanceObj& inst, const SessionObj& s, const SpaceObj& sp, XrTime time,
                     Eigen::Isometry3d* T_stage);

bool locate_action(const InstanceObj& inst, const SessionObj& s, const SpaceObj& sp, XrTime time,
                   Eigen::Isometry3d* T_stage) {
  auto it = g_actions.find(sp.action);
  if (it == g_actions.end()) return false;
  const ActionObj& a = *it->second;
  const auto st = a.state.find(sp.subaction);
  if (st == a.state.end() || !st->second.active) return false;
  const std::string* sub = path_string(inst, sp.subaction);
  for (const auto& src : a.bound_sources) {
    if (!source_under(src, sub)) continue;
    const SourceKind k = source_kind(src);
    if (k != SourceKind::kAimPose && k != SourceKind::kGripPose) continue;
    if (s.automation.active) {
      // Injected: the pose in another space (never an action space, so this does not recurse).
      const auto inj = s.automation.poses.find(src);
      if (inj == s.automation.poses.end()) return false;
      const auto base = g_spaces.find(inj->second.first);
      Eigen::Isometry3d T_stage_base;
      if (base == g_spaces.end() || base->second->is_action ||
          !locate_in_stage(inst, s, *base->second, time, &T_stage_base))
        return false;
      *T_stage = T_stage_base * inj->second.second * sp.T_base_space;
      return true;
    }
    const TraceSample& sample = inst.trace.at(trace_time_s(s, time));
    if (!sample.tracked) return false;
    *T_stage = sample.T_stage_aim * sp.T_base_space;
    return true;
  }
  return false;
}

bool locate_in_stage(const InstanceObj& inst, const SessionObj& s, const SpaceObj& sp, XrTime time,
                     Eigen::Isometry3d* T_stage) {
  if (sp.is_action) return locate_action(inst, s, sp, time, T_stage);
  switch (sp.reference) {
    case XR_REFERENCE_SPACE_TYPE_STAGE: *T_stage = sp.T_base_space; return true;
    case XR_REFERENCE_SPACE_TYPE_LOCAL: *T_stage = inst.T_stage_local * sp.T_base_space; return true;
    case XR_REFERENCE_SPACE_TYPE_VIEW:
      *T_stage = inst.trace.at(trace_time_s(s, time)).T_stage_head * sp.T_base_space;
      return true;
    default: return false;
  }
}

// ---- the entry points --------------------------------------------------------------------------------

XRAPI_ATTR XrResult XRAPI_CALL GetInstanceProcAddr(XrInstance instance, const char* name, PFN_xrVoidFunction* function);

std::vector<XrExtensionProperties> offered_extensions() {
  std::vector<XrExtensionProperties> out;
  if (Options::from_env().offer_headless) {
    XrExtensionProperties p{XR_TYPE_EXTENSION_PROPERTIES};
    std::snprintf(p.extensionName, sizeof p.extensionName, "%s", XR_MND_HEADLESS_EXTENSION_NAME);
    p.extensionVersion = XR_MND_headless_SPEC_VERSION;
    out.push_back(p);
  }
  XrExtensionProperties gl{XR_TYPE_EXTENSION_PROPERTIES};
  std::snprintf(gl.extensionName, sizeof gl.extensionName, "%s", XR_KHR_OPENGL_ENABLE_EXTENSION_NAME);
  gl.extensionVersion = XR_KHR_opengl_enable_SPEC_VERSION;
  out.push_back(gl);
  XrExtensionProperties egl{XR_TYPE_EXTENSION_PROPERTIES};
  std::snprintf(egl.extensionName, sizeof egl.extensionName, "%s", kEglEnableExtension);
  egl.extensionVersion = 1;
  out.push_back(egl);
  XrExtensionProperties a{XR_TYPE_EXTENSION_PROPERTIES};
  std::snprintf(a.extensionName, sizeof a.extensionName, "%s", XR_EXT_CONFORMANCE_AUTOMATION_EXTENSION_NAME);
  a.extensionVersion = XR_EXT_conformance_automation_SPEC_VERSION;
  out.push_back(a);
  return out;
}

XRAPI_ATTR XrResult XRAPI_CALL EnumerateApiLayerProperties(uint32_t capacity, uint32_t* count, XrApiLayerProperties*) {
  if (count == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  *count = 0;  // layers are the loader's business
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL EnumerateInstanceExtensionProperties(const char* layer, uint32_t capacity,
                                                                    uint32_t* count, XrExtensionProperties* props) {
  if (layer != nullptr && *layer != '\0') return XR_ERROR_API_LAYER_NOT_PRESENT;
  if (count == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  const auto ext = offered_extensions();
  *count = static_cast<uint32_t>(ext.size());
  if (capacity == 0) return XR_SUCCESS;
  if (capacity < ext.size()) return XR_ERROR_SIZE_INSUFFICIENT;
  if (props == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  for (size_t i = 0; i < ext.size(); ++i) {
    if (props[i].type != XR_TYPE_EXTENSION_PROPERTIES) return XR_ERROR_VALIDATION_FAILURE;
    std::memcpy(props[i].extensionName, ext[i].extensionName, sizeof ext[i].extensionName);
    props[i].extensionVersion = ext[i].extensionVersion;
  }
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL CreateInstance(const XrInstanceCreateInfo* info, XrInstance* instance) {
  CHECK_TYPE(info, XR_TYPE_INSTANCE_CREATE_INFO);
  if (instance == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  const XrApplicationInfo& app = info->applicationInfo;
  if (!bounded(app.applicationName, sizeof app.applicationName) ||
      !bounded(app.engineName, sizeof app.engineName))
    return XR_ERROR_VALIDATION_FAILURE;
  if (app.applicationName[0] == '\0') return XR_ERROR_NAME_INVALID;
  if (XR_VERSION_MAJOR(app.apiVersion) != 1 || XR_VERSION_MINOR(app.apiVersion) != 0)
    return XR_ERROR_API_VERSION_UNSUPPORTED;
  auto inst = std::make_unique<InstanceObj>();
  inst->options = Options::from_env();
  if (info->enabledExtensionCount > 0 && info->enabledExtensionNames == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  for (uint32_t i = 0; i < info->enabledExtensionCount; ++i) {
    const std::string name = info->enabledExtensionNames[i] ? info->enabledExtensionNames[i] : "";
    if (name == XR_MND_HEADLESS_EXTENSION_NAME && inst->options.offer_headless) {
      inst->headless = true;
    } else if (name == XR_EXT_CONFORMANCE_AUTOMATION_EXTENSION_NAME) {
      inst->automation = true;
    } else if (name == XR_KHR_OPENGL_ENABLE_EXTENSION_NAME) {
      inst->opengl = true;
    } else if (name == kEglEnableExtension) {
      inst->egl = true;
    } else {
      return XR_ERROR_EXTENSION_NOT_PRESENT;
    }
  }
  if (inst->egl && !inst->opengl) {
    log_error("XR_MNDX_egl_enable needs XR_KHR_opengl_enable enabled as well");
    return XR_ERROR_EXTENSION_NOT_PRESENT;  // 1.0 has no EXTENSION_DEPENDENCY_NOT_ENABLED
  }
  if (!inst->options.eye_size_ok) {
    log_error("SIM_HEADSET_EYE_SIZE=" + env_or("SIM_HEADSET_EYE_SIZE", "") + " is not WxH within [16, 4096]");
    return XR_ERROR_INITIALIZATION_FAILED;
  }
  if (inst->options.capture != "select" && inst->options.capture != "all") {
    log_error("SIM_HEADSET_CAPTURE=" + inst->options.capture + " is not select or all");
    return XR_ERROR_INITIALIZATION_FAILED;
  }
  if (!inst->options.capture_dir.empty() && ::mkdir(inst->options.capture_dir.c_str(), 0755) != 0 && errno != EEXIST) {
    log_error("SIM_HEADSET_CAPTURE_DIR=" + inst->options.capture_dir + ": cannot create it (" + std::strerror(errno) + ")");
    return XR_ERROR_INITIALIZATION_FAILED;
  }
  if (inst->options.unfocused_from_s == -2.0) {
    log_error("SIM_HEADSET_UNFOCUSED=" + env_or("SIM_HEADSET_UNFOCUSED", "") + " is not 't0,t1' (trace seconds)");
    return XR_ERROR_INITIALIZATION_FAILED;
  }
  if (find_profile(inst->options.profile) == nullptr) {
    log_error("SIM_HEADSET_PROFILE=" + inst->options.profile + " is not a profile this headset has");
    return XR_ERROR_INITIALIZATION_FAILED;
  }
  if (!inst->options.trace_path.empty()) {
    try {
      inst->trace = Trace::load(inst->options.trace_path);
    } catch (const TraceError& e) {
      log_error(std::string("bad trace (SIM_HEADSET_TRACE): ") + e.what());
      return XR_ERROR_INITIALIZATION_FAILED;
    }
  }
  inst->session_failures_left = inst->options.fail_create_session;
  // LOCAL: gravity aligned, at the head's first position.
  inst->T_stage_local.translation() = inst->trace.samples().front().T_stage_head.translation();
  std::lock_guard<std::mutex> lock(g_mutex);
  const uint64_t id = g_next_id++;
  g_instances.emplace(id, std::move(inst));
  *instance = handle_of<XrInstance>(id);
  return XR_SUCCESS;
}

void destroy_session_locked(uint64_t id) {
  auto session = g_sessions.find(id);
  for (auto it = g_swapchains.begin(); it != g_swapchains.end();) {
    if (it->second->session != id) {
      ++it;
      continue;
    }
    if (session != g_sessions.end() && session->second->gl) session->second->gl->delete_textures(it->second->textures);
    it = g_swapchains.erase(it);
  }
  for (auto it = g_spaces.begin(); it != g_spaces.end();) {
    it = it->second->session == id ? g_spaces.erase(it) : std::next(it);
  }
  for (auto& [aid, set] : g_action_sets) {
    if (set->attached_session == id) set->attached_session = 0;
  }
  auto s = g_sessions.find(id);
  if (s != g_sessions.end()) {
    auto inst = g_instances.find(s->second->instance);
    if (inst != g_instances.end()) {
      inst->second->session = 0;
      // Drop queued events of the destroyed session.
      auto& ev = inst->second->events;
      ev.erase(std::remove_if(ev.begin(), ev.end(),
                              [&](const XrEventDataBuffer& b) {
                                if (b.type == XR_TYPE_EVENT_DATA_SESSION_STATE_CHANGED)
                                  return id_of(reinterpret_cast<const XrEventDataSessionStateChanged&>(b).session) == id;
                                if (b.type == XR_TYPE_EVENT_DATA_INTERACTION_PROFILE_CHANGED)
                                  return id_of(reinterpret_cast<const XrEventDataInteractionProfileChanged&>(b).session) == id;
                                return false;
                              }),
               ev.end());
    }
    g_sessions.erase(s);
  }
}

XRAPI_ATTR XrResult XRAPI_CALL DestroyInstance(XrInstance instance) {
  std::lock_guard<std::mutex> lock(g_mutex);
  const uint64_t id = id_of(instance);
  if (!lookup(g_instances, instance)) return XR_ERROR_HANDLE_INVALID;
  std::vector<uint64_t> sessions;
  for (auto& [sid, s] : g_sessions) {
    if (s->instance == id) sessions.push_back(sid);
  }
  for (auto sid : sessions) destroy_session_locked(sid);
  for (auto it = g_actions.begin(); it != g_actions.end();) it = it->second->instance == id ? g_actions.erase(it) : std::next(it);
  for (auto it = g_action_sets.begin(); it != g_action_sets.end();)
    it = it->second->instance == id ? g_action_sets.erase(it) : std::next(it);
  g_instances.erase(id);
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL GetInstanceProperties(XrInstance instance, XrInstanceProperties* props) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!lookup(g_instances, instance)) return XR_ERROR_HANDLE_INVALID;
  CHECK_TYPE(props, XR_TYPE_INSTANCE_PROPERTIES);
  props->runtimeVersion = XR_MAKE_VERSION(0, 1, 0);
  std::snprintf(props->runtimeName, sizeof props->runtimeName, "%s", kRuntimeName);
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL PollEvent(XrInstance instance, XrEventDataBuffer* event) {
  std::lock_guard<std::mutex> lock(g_mutex);
  InstanceObj* inst = lookup(g_instances, instance);
  if (!inst) return XR_ERROR_HANDLE_INVALID;
  CHECK_TYPE(event, XR_TYPE_EVENT_DATA_BUFFER);
  if (inst->events.empty()) return XR_EVENT_UNAVAILABLE;
  *event = inst->events.front();
  inst->events.pop_front();
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL ResultToString(XrInstance instance, XrResult value, char buffer[XR_MAX_RESULT_STRING_SIZE]) {
  {
    std::lock_guard<std::mutex> lock(g_mutex);
    if (!lookup(g_instances, instance)) return XR_ERROR_HANDLE_INVALID;
  }
  if (buffer == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  const char* name = nullptr;
  switch (value) {
#define SIM_RESULT_CASE(n, v) \
  case n: name = #n; break;
    XR_LIST_ENUM_XrResult(SIM_RESULT_CASE)
#undef SIM_RESULT_CASE
    default: break;
  }
  if (name) {
    std::snprintf(buffer, XR_MAX_RESULT_STRING_SIZE, "%s", name);
  } else {
    std::snprintf(buffer, XR_MAX_RESULT_STRING_SIZE, "XR_UNKNOWN_%s_%d", value >= 0 ? "SUCCESS" : "FAILURE",
                  static_cast<int>(value));
  }
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL StructureTypeToString(XrInstance instance, XrStructureType value,
                                                     char buffer[XR_MAX_STRUCTURE_NAME_SIZE]) {
  {
    std::lock_guard<std::mutex> lock(g_mutex);
    if (!lookup(g_instances, instance)) return XR_ERROR_HANDLE_INVALID;
  }
  if (buffer == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  const char* name = nullptr;
  switch (value) {
#define SIM_TYPE_CASE(n, v) \
  case n: name = #n; break;
    XR_LIST_ENUM_XrStructureType(SIM_TYPE_CASE)
#undef SIM_TYPE_CASE
    default: break;
  }
  if (name) {
    std::snprintf(buffer, XR_MAX_STRUCTURE_NAME_SIZE, "%s", name);
  } else {
    std::snprintf(buffer, XR_MAX_STRUCTURE_NAME_SIZE, "XR_UNKNOWN_STRUCTURE_TYPE_%d", static_cast<int>(value));
  }
  return XR_SUCCESS;
}

// ---- system ----------------------------------------------------------------------------------------

XRAPI_ATTR XrResult XRAPI_CALL GetSystem(XrInstance instance, const XrSystemGetInfo* info, XrSystemId* system) {
  std::lock_guard<std::mutex> lock(g_mutex);
  InstanceObj* inst = lookup(g_instances, instance);
  if (!inst) return XR_ERROR_HANDLE_INVALID;
  CHECK_TYPE(info, XR_TYPE_SYSTEM_GET_INFO);
  if (system == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  if (info->formFactor == XR_FORM_FACTOR_HANDHELD_DISPLAY) return XR_ERROR_FORM_FACTOR_UNSUPPORTED;
  if (info->formFactor != XR_FORM_FACTOR_HEAD_MOUNTED_DISPLAY) return XR_ERROR_VALIDATION_FAILURE;
  inst->system_queried = true;
  *system = kSystemId;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL GetSystemProperties(XrInstance instance, XrSystemId system, XrSystemProperties* props) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!lookup(g_instances, instance)) return XR_ERROR_HANDLE_INVALID;
  if (system != kSystemId) return XR_ERROR_SYSTEM_INVALID;
  CHECK_TYPE(props, XR_TYPE_SYSTEM_PROPERTIES);
  props->systemId = kSystemId;
  props->vendorId = 0x5356;  // "SV"
  std::snprintf(props->systemName, sizeof props->systemName, "SpaceVLA simulated headset (trace-driven)");
  props->graphicsProperties.maxSwapchainImageWidth = 4096;
  props->graphicsProperties.maxSwapchainImageHeight = 4096;
  props->graphicsProperties.maxLayerCount = XR_MIN_COMPOSITION_LAYERS_SUPPORTED;
  props->trackingProperties.orientationTracking = XR_TRUE;
  props->trackingProperties.positionTracking = XR_TRUE;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL EnumerateEnvironmentBlendModes(XrInstance instance, XrSystemId system,
                                                              XrViewConfigurationType view, uint32_t capacity,
                                                              uint32_t* count, XrEnvironmentBlendMode* modes) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!lookup(g_instances, instance)) return XR_ERROR_HANDLE_INVALID;
  if (system != kSystemId) return XR_ERROR_SYSTEM_INVALID;
  if (view != XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO) return XR_ERROR_VIEW_CONFIGURATION_TYPE_UNSUPPORTED;
  return two_call(capacity, count, modes, std::vector<XrEnvironmentBlendMode>{XR_ENVIRONMENT_BLEND_MODE_OPAQUE});
}

XRAPI_ATTR XrResult XRAPI_CALL EnumerateViewConfigurations(XrInstance instance, XrSystemId system, uint32_t capacity,
                                                           uint32_t* count, XrViewConfigurationType* types) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!lookup(g_instances, instance)) return XR_ERROR_HANDLE_INVALID;
  if (system != kSystemId) return XR_ERROR_SYSTEM_INVALID;
  return two_call(capacity, count, types,
                  std::vector<XrViewConfigurationType>{XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO});
}

XRAPI_ATTR XrResult XRAPI_CALL GetViewConfigurationProperties(XrInstance instance, XrSystemId system,
                                                              XrViewConfigurationType view,
                                                              XrViewConfigurationProperties* props) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!lookup(g_instances, instance)) return XR_ERROR_HANDLE_INVALID;
  if (system != kSystemId) return XR_ERROR_SYSTEM_INVALID;
  if (view != XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO) return XR_ERROR_VIEW_CONFIGURATION_TYPE_UNSUPPORTED;
  CHECK_TYPE(props, XR_TYPE_VIEW_CONFIGURATION_PROPERTIES);
  props->viewConfigurationType = view;
  props->fovMutable = XR_FALSE;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL EnumerateViewConfigurationViews(XrInstance instance, XrSystemId system,
                                                               XrViewConfigurationType view, uint32_t capacity,
                                                               uint32_t* count, XrViewConfigurationView* views) {
  std::lock_guard<std::mutex> lock(g_mutex);
  InstanceObj* inst = lookup(g_instances, instance);
  if (!inst) return XR_ERROR_HANDLE_INVALID;
  if (system != kSystemId) return XR_ERROR_SYSTEM_INVALID;
  if (view != XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO) return XR_ERROR_VIEW_CONFIGURATION_TYPE_UNSUPPORTED;
  if (count == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  *count = 2;
  if (capacity == 0) return XR_SUCCESS;
  if (capacity < 2) return XR_ERROR_SIZE_INSUFFICIENT;
  if (views == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  for (int i = 0; i < 2; ++i) {
    CHECK_TYPE(&views[i], XR_TYPE_VIEW_CONFIGURATION_VIEW);
    views[i].recommendedImageRectWidth = inst->options.eye_width;
    views[i].recommendedImageRectHeight = inst->options.eye_height;
    views[i].maxImageRectWidth = kMaxImageSide;
    views[i].maxImageRectHeight = kMaxImageSide;
    views[i].recommendedSwapchainSampleCount = 1;
    views[i].maxSwapchainSampleCount = 4;
  }
  return XR_SUCCESS;
}

// ---- session -----------------------------------------------------------------------------------------

XRAPI_ATTR XrResult XRAPI_CALL CreateSession(XrInstance instance, const XrSessionCreateInfo* info, XrSession* session) {
  std::lock_guard<std::mutex> lock(g_mutex);
  InstanceObj* inst = lookup(g_instances, instance);
  if (!inst) return XR_ERROR_HANDLE_INVALID;
  CHECK_TYPE(info, XR_TYPE_SESSION_CREATE_INFO);
  if (session == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  if (info->systemId != kSystemId) return XR_ERROR_SYSTEM_INVALID;
  SessionBinding binding = binding_from_chain(info->next, inst->opengl, inst->egl);
  if (binding.result != XR_SUCCESS) {
    log_error(binding.message);
    return binding.result;
  }
  if (binding.binding) {
    // XR_KHR_opengl_enable: the application must have asked what GL it needs before it makes a session.
    if (!inst->gl_requirements_queried) return XR_ERROR_GRAPHICS_REQUIREMENTS_CALL_MISSING;
  } else if (!inst->headless) {
    return XR_ERROR_GRAPHICS_DEVICE_INVALID;  // no binding needs XR_MND_headless
  }
  if (inst->session != 0) return XR_ERROR_LIMIT_REACHED;
  if (inst->session_failures_left > 0) {
    --inst->session_failures_left;
    log_error("xrCreateSession fails on purpose (SIM_HEADSET_FAIL_CREATE_SESSION=" +
              std::to_string(inst->options.fail_create_session) + ", " +
              std::to_string(inst->session_failures_left) + " failures left)");
    return XR_ERROR_RUNTIME_FAILURE;
  }
  auto s = std::make_unique<SessionObj>();
  s->instance = id_of(instance);
  s->gl = std::move(binding.binding);
  const uint64_t id = g_next_id++;
  SessionObj& ref = *s;
  g_sessions.emplace(id, std::move(s));
  inst->session = id;
  set_state(*inst, id, ref, XR_SESSION_STATE_IDLE, kDeterministicEpochNs);
  set_state(*inst, id, ref, XR_SESSION_STATE_READY, kDeterministicEpochNs);
  *session = handle_of<XrSession>(id);
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL DestroySession(XrSession session) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!lookup(g_sessions, session)) return XR_ERROR_HANDLE_INVALID;
  destroy_session_locked(id_of(session));
  return XR_SUCCESS;
}

// The session and its instance, or an error.
#define SESSION_OR_RETURN(session, s, inst)                                   \
  SessionObj* s = lookup(g_sessions, session);                                \
  if (!s) return XR_ERROR_HANDLE_INVALID;                                     \
  InstanceObj* inst = g_instances.at(s->instance).get();                      \
  (void)inst

XRAPI_ATTR XrResult XRAPI_CALL BeginSession(XrSession session, const XrSessionBeginInfo* info) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_SESSION_BEGIN_INFO);
  if (info->primaryViewConfigurationType != XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO)
    return XR_ERROR_VIEW_CONFIGURATION_TYPE_UNSUPPORTED;
  if (s->running) return XR_ERROR_SESSION_RUNNING;
  if (s->state != XR_SESSION_STATE_READY) return XR_ERROR_SESSION_NOT_READY;
  s->running = true;
  s->frames_waited = 0;
  s->frame_waited = s->frame_begun = false;
  if (inst->options.realtime) {
    s->wall_t0 = std::chrono::steady_clock::now();
    s->t0 = std::chrono::duration_cast<std::chrono::nanoseconds>(s->wall_t0.time_since_epoch()).count() + kPeriodNs;
  } else {
    s->t0 = kDeterministicEpochNs + kPeriodNs;
  }
  s->last_display = 0;
  const XrTime t = s->t0 - kPeriodNs;
  set_state(*inst, id_of(session), *s, XR_SESSION_STATE_SYNCHRONIZED, t);
  set_state(*inst, id_of(session), *s, XR_SESSION_STATE_VISIBLE, t);
  set_state(*inst, id_of(session), *s, XR_SESSION_STATE_FOCUSED, t);
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL EndSession(XrSession session) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  if (!s->running) return XR_ERROR_SESSION_NOT_RUNNING;
  if (s->state != XR_SESSION_STATE_STOPPING) return XR_ERROR_SESSION_NOT_STOPPING;
  s->running = false;
  const XrTime t = now_time(*s);
  set_state(*inst, id_of(session), *s, XR_SESSION_STATE_IDLE, t);
  if (s->exit_requested) {
    set_state(*inst, id_of(session), *s, XR_SESSION_STATE_EXITING, t);
  } else {
    set_state(*inst, id_of(session), *s, XR_SESSION_STATE_READY, t);
  }
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL RequestExitSession(XrSession session) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  if (!s->running) return XR_ERROR_SESSION_NOT_RUNNING;
  s->exit_requested = true;
  begin_stopping(*inst, id_of(session), *s, now_time(*s));
  return XR_SUCCESS;
}

// ---- frame loop -----------------------------------------------------------------------------------------

XRAPI_ATTR XrResult XRAPI_CALL WaitFrame(XrSession session, const XrFrameWaitInfo* wait, XrFrameState* state) {
  XrTime display = 0;
  std::chrono::steady_clock::time_point wake;
  bool realtime = false;
  {
    std::lock_guard<std::mutex> lock(g_mutex);
    SESSION_OR_RETURN(session, s, inst);
    if (wait != nullptr && wait->type != XR_TYPE_FRAME_WAIT_INFO) return XR_ERROR_VALIDATION_FAILURE;
    CHECK_TYPE(state, XR_TYPE_FRAME_STATE);
    if (!s->running) return XR_ERROR_SESSION_NOT_RUNNING;
    display = s->t0 + s->frames_waited * kPeriodNs;
    ++s->frames_waited;
    s->frame_waited = true;
    s->last_display = display;
    realtime = inst->options.realtime;
    wake = s->wall_t0 + std::chrono::nanoseconds(display - s->t0);
    // Input focus taken away (and given back) over the configured window.
    const double t_s = trace_time_s(*s, display);
    const bool unfocused = t_s >= inst->options.unfocused_from_s && t_s < inst->options.unfocused_until_s;
    if (unfocused && s->state == XR_SESSION_STATE_FOCUSED) {
      set_state(*inst, id_of(session), *s, XR_SESSION_STATE_VISIBLE, display);
    } else if (!unfocused && s->state == XR_SESSION_STATE_VISIBLE && !s->exit_requested) {
      set_state(*inst, id_of(session), *s, XR_SESSION_STATE_FOCUSED, display);
    }
    // The trace has ended: the headset asks the application to stop (STOPPING, then EXITING).
    if (inst->trace.has_end() && trace_time_s(*s, display) > inst->trace.end_s() &&
        s->state != XR_SESSION_STATE_STOPPING) {
      s->exit_requested = true;
      begin_stopping(*inst, id_of(session), *s, display);
    }
    state->predictedDisplayTime = display;
    state->predictedDisplayPeriod = kPeriodNs;
    state->shouldRender = (s->state == XR_SESSION_STATE_VISIBLE || s->state == XR_SESSION_STATE_FOCUSED) ? XR_TRUE : XR_FALSE;
  }
  // Pacing happens outside the lock: a 90 Hz display wakes the application one period ahead.
  if (realtime) std::this_thread::sleep_until(wake);
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL BeginFrame(XrSession session, const XrFrameBeginInfo* info) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  if (info != nullptr && info->type != XR_TYPE_FRAME_BEGIN_INFO) return XR_ERROR_VALIDATION_FAILURE;
  if (!s->running) return XR_ERROR_SESSION_NOT_RUNNING;
  if (!s->frame_waited) return XR_ERROR_CALL_ORDER_INVALID;
  s->frame_waited = false;
  if (s->frame_begun) return XR_FRAME_DISCARDED;  // the previous begun frame is dropped
  s->frame_begun = true;
  return XR_SUCCESS;
}

// Saves the two views of `layer` side by side (left | right) as PNG and appends a line to
// captures.jsonl. A failure is reported on stderr once and ends capturing: the frame still counts.
void capture_frame(InstanceObj& inst, SessionObj& s, const XrCompositionLayerProjection& layer, XrTime display,
                   const char* reason) {
  std::vector<uint8_t> eye[2];
  int w[2] = {0, 0}, h[2] = {0, 0};
  std::string error;
  for (int v = 0; v < 2; ++v) {
    const XrSwapchainSubImage& sub = layer.views[v].subImage;
    const SwapchainObj& sc = *lookup(g_swapchains, sub.swapchain);
    w[v] = sub.imageRect.extent.width;
    h[v] = sub.imageRect.extent.height;
    if (!s.gl->read_rgba(sc.textures[static_cast<size_t>(sc.last_released)], sc.width, sc.height, sub.imageRect.offset.x,
                         sub.imageRect.offset.y, w[v], h[v], &eye[v], &error)) {
      log_error("capture stopped: " + error);
      inst.options.capture_dir.clear();
      return;
    }
  }
  const int width = w[0] + w[1], height = std::max(h[0], h[1]);
  std::vector<uint8_t> both(static_cast<size_t>(width) * height * 4, 0);
  for (int v = 0; v < 2; ++v) {
    const int x0 = v == 0 ? 0 : w[0];
    for (int r = 0; r < h[v]; ++r) {
      std::memcpy(both.data() + (static_cast<size_t>(r) * width + x0) * 4, eye[v].data() + static_cast<size_t>(r) * w[v] * 4,
                  static_cast<size_t>(w[v]) * 4);
    }
  }
  char name[64];
  std::snprintf(name, sizeof name, "frame_%06lld.png", static_cast<long long>(s.frames_ended - 1));
  const std::string path = inst.options.capture_dir + "/" + name;
  if (!write_png_rgb(path, both, width, height, &error)) {
    log_error("capture stopped (SIM_HEADSET_CAPTURE_DIR): " + error);
    inst.options.capture_dir.clear();
    return;
  }
  ++s.captures;
  std::ofstream log(inst.options.capture_dir + "/captures.jsonl", std::ios::app);
  char line[320];
  std::snprintf(line, sizeof line,
                "{\"file\": \"%s\", \"frame\": %lld, \"display_time_ns\": %lld, \"trace_time_s\": %.4f, "
                "\"reason\": \"%s\", \"width\": %d, \"height\": %d, \"left_width\": %d}",
                name, static_cast<long long>(s.frames_ended - 1), static_cast<long long>(display),
                trace_time_s(s, display), reason, width, height, w[0]);
  log << line << "\n";
}

XRAPI_ATTR XrResult XRAPI_CALL EndFrame(XrSession session, const XrFrameEndInfo* info) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_FRAME_END_INFO);
  if (!s->running) return XR_ERROR_SESSION_NOT_RUNNING;
  if (!s->frame_begun) return XR_ERROR_CALL_ORDER_INVALID;
  if (info->displayTime <= 0) return XR_ERROR_TIME_INVALID;
  if (info->environmentBlendMode != XR_ENVIRONMENT_BLEND_MODE_OPAQUE) return XR_ERROR_ENVIRONMENT_BLEND_MODE_UNSUPPORTED;
  if (info->layerCount > XR_MIN_COMPOSITION_LAYERS_SUPPORTED) return XR_ERROR_LAYER_LIMIT_EXCEEDED;
  if (info->layerCount > 0 && info->layers == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  // Layers: projection layers of this session's swapchains (a headless session has none, so no layer
  // of it can be valid).
  std::vector<const XrCompositionLayerProjection*> projections;
  for (uint32_t i = 0; i < info->layerCount; ++i) {
    const XrCompositionLayerBaseHeader* layer = info->layers[i];
    if (layer == nullptr || layer->type != XR_TYPE_COMPOSITION_LAYER_PROJECTION) return XR_ERROR_LAYER_INVALID;
    const auto* proj = reinterpret_cast<const XrCompositionLayerProjection*>(layer);
    SpaceObj* space = lookup(g_spaces, proj->space);
    if (!space || space->session != id_of(session)) return XR_ERROR_HANDLE_INVALID;
    if (proj->viewCount != 2 || proj->views == nullptr) return XR_ERROR_VALIDATION_FAILURE;
    for (uint32_t v = 0; v < 2; ++v) {
      const XrCompositionLayerProjectionView& view = proj->views[v];
      if (view.type != XR_TYPE_COMPOSITION_LAYER_PROJECTION_VIEW) return XR_ERROR_VALIDATION_FAILURE;
      if (!pose_valid(view.pose)) return XR_ERROR_POSE_INVALID;
      SwapchainObj* sc = lookup(g_swapchains, view.subImage.swapchain);
      if (!sc || sc->session != id_of(session)) return XR_ERROR_HANDLE_INVALID;
      if (sc->last_released < 0) return XR_ERROR_LAYER_INVALID;  // nothing rendered into it yet
      if (view.subImage.imageArrayIndex != 0) return XR_ERROR_VALIDATION_FAILURE;
      const XrRect2Di& r = view.subImage.imageRect;
      if (r.offset.x < 0 || r.offset.y < 0 || r.extent.width <= 0 || r.extent.height <= 0 ||
          static_cast<int64_t>(r.offset.x) + r.extent.width > sc->width ||
          static_cast<int64_t>(r.offset.y) + r.extent.height > sc->height)
        return XR_ERROR_SWAPCHAIN_RECT_INVALID;
    }
    projections.push_back(proj);
  }
  s->frame_begun = false;
  ++s->frames_ended;
  // What the headset showed: the first projection layer, both eyes side by side.
  const bool select_down = inst->trace.at(trace_time_s(*s, info->displayTime)).select;
  const bool select_edge = select_down && !s->select_was_down;
  s->select_was_down = select_down;
  if (!inst->options.capture_dir.empty() && !projections.empty() && s->gl &&
      (inst->options.capture == "all" || select_edge)) {
    capture_frame(*inst, *s, *projections.front(), info->displayTime, select_edge ? "select" : "all");
  }
  return XR_SUCCESS;
}

// ---- spaces -----------------------------------------------------------------------------------------------

XRAPI_ATTR XrResult XRAPI_CALL EnumerateReferenceSpaces(XrSession session, uint32_t capacity, uint32_t* count,
                                                        XrReferenceSpaceType* spaces) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  return two_call(capacity, count, spaces,
                  std::vector<XrReferenceSpaceType>{XR_REFERENCE_SPACE_TYPE_VIEW, XR_REFERENCE_SPACE_TYPE_LOCAL,
                                                    XR_REFERENCE_SPACE_TYPE_STAGE});
}

XRAPI_ATTR XrResult XRAPI_CALL CreateReferenceSpace(XrSession session, const XrReferenceSpaceCreateInfo* info,
                                                    XrSpace* space) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_REFERENCE_SPACE_CREATE_INFO);
  if (space == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  if (info->referenceSpaceType != XR_REFERENCE_SPACE_TYPE_VIEW && info->referenceSpaceType != XR_REFERENCE_SPACE_TYPE_LOCAL &&
      info->referenceSpaceType != XR_REFERENCE_SPACE_TYPE_STAGE)
    return XR_ERROR_REFERENCE_SPACE_UNSUPPORTED;
  if (!pose_valid(info->poseInReferenceSpace)) return XR_ERROR_POSE_INVALID;
  auto sp = std::make_unique<SpaceObj>();
  sp->session = id_of(session);
  sp->reference = info->referenceSpaceType;
  sp->T_base_space = from_xr(info->poseInReferenceSpace);
  const uint64_t id = g_next_id++;
  g_spaces.emplace(id, std::move(sp));
  *space = handle_of<XrSpace>(id);
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL GetReferenceSpaceBoundsRect(XrSession session, XrReferenceSpaceType type, XrExtent2Df* bounds) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  if (bounds == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  if (type != XR_REFERENCE_SPACE_TYPE_VIEW && type != XR_REFERENCE_SPACE_TYPE_LOCAL && type != XR_REFERENCE_SPACE_TYPE_STAGE)
    return XR_ERROR_REFERENCE_SPACE_UNSUPPORTED;
  if (type == XR_REFERENCE_SPACE_TYPE_STAGE) {
    *bounds = {3.0f, 3.0f};
    return XR_SUCCESS;
  }
  *bounds = {0.0f, 0.0f};
  return XR_SPACE_BOUNDS_UNAVAILABLE;
}

XRAPI_ATTR XrResult XRAPI_CALL CreateActionSpace(XrSession session, const XrActionSpaceCreateInfo* info, XrSpace* space) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_ACTION_SPACE_CREATE_INFO);
  if (space == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  ActionObj* a = lookup(g_actions, info->action);
  if (!a || a->instance != s->instance) return XR_ERROR_HANDLE_INVALID;
  if (a->type != XR_ACTION_TYPE_POSE_INPUT) return XR_ERROR_ACTION_TYPE_MISMATCH;
  if (info->subactionPath != XR_NULL_PATH) {
    if (!path_string(*inst, info->subactionPath)) return XR_ERROR_PATH_INVALID;
    if (std::find(a->subaction_paths.begin(), a->subaction_paths.end(), info->subactionPath) == a->subaction_paths.end())
      return XR_ERROR_PATH_UNSUPPORTED;
  }
  if (!pose_valid(info->poseInActionSpace)) return XR_ERROR_POSE_INVALID;
  auto sp = std::make_unique<SpaceObj>();
  sp->session = id_of(session);
  sp->is_action = true;
  sp->action = id_of(info->action);
  sp->subaction = info->subactionPath;
  sp->T_base_space = from_xr(info->poseInActionSpace);
  const uint64_t id = g_next_id++;
  g_spaces.emplace(id, std::move(sp));
  *space = handle_of<XrSpace>(id);
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL LocateSpace(XrSpace space, XrSpace base, XrTime time, XrSpaceLocation* location) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SpaceObj* sp = lookup(g_spaces, space);
  SpaceObj* bp = lookup(g_spaces, base);
  if (!sp || !bp) return XR_ERROR_HANDLE_INVALID;
  CHECK_TYPE(location, XR_TYPE_SPACE_LOCATION);
  if (time <= 0) return XR_ERROR_TIME_INVALID;
  if (sp->session != bp->session) return XR_ERROR_VALIDATION_FAILURE;
  const SessionObj& s = *g_sessions.at(sp->session);
  const InstanceObj& inst = *g_instances.at(s.instance);
  for (auto* n = static_cast<XrBaseOutStructure*>(location->next); n != nullptr; n = n->next) {
    if (n->type == XR_TYPE_SPACE_VELOCITY) reinterpret_cast<XrSpaceVelocity*>(n)->velocityFlags = 0;
  }
  Eigen::Isometry3d T_stage_space, T_stage_base;
  if (!locate_in_stage(inst, s, *sp, time, &T_stage_space) || !locate_in_stage(inst, s, *bp, time, &T_stage_base)) {
    location->locationFlags = 0;
    location->pose = to_xr(Eigen::Isometry3d::Identity());
    return XR_SUCCESS;
  }
  location->pose = to_xr(T_stage_base.inverse() * T_stage_space);
  location->locationFlags = XR_SPACE_LOCATION_ORIENTATION_VALID_BIT | XR_SPACE_LOCATION_POSITION_VALID_BIT |
                            XR_SPACE_LOCATION_ORIENTATION_TRACKED_BIT | XR_SPACE_LOCATION_POSITION_TRACKED_BIT;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL DestroySpace(XrSpace space) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!lookup(g_spaces, space)) return XR_ERROR_HANDLE_INVALID;
  g_spaces.erase(id_of(space));
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL LocateViews(XrSession session, const XrViewLocateInfo* info, XrViewState* view_state,
                                           uint32_t capacity, uint32_t* count, XrView* views) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_VIEW_LOCATE_INFO);
  CHECK_TYPE(view_state, XR_TYPE_VIEW_STATE);
  if (count == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  if (info->viewConfigurationType != XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO)
    return XR_ERROR_VIEW_CONFIGURATION_TYPE_UNSUPPORTED;
  if (info->displayTime <= 0) return XR_ERROR_TIME_INVALID;
  SpaceObj* base = lookup(g_spaces, info->space);
  if (!base || base->session != id_of(session)) return XR_ERROR_HANDLE_INVALID;
  *count = 2;
  if (capacity == 0) return XR_SUCCESS;
  if (capacity < 2) return XR_ERROR_SIZE_INSUFFICIENT;
  if (views == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  for (uint32_t i = 0; i < 2; ++i) CHECK_TYPE(&views[i], XR_TYPE_VIEW);
  Eigen::Isometry3d T_stage_base;
  view_state->viewStateFlags = 0;
  if (!locate_in_stage(*inst, *s, *base, info->displayTime, &T_stage_base)) return XR_SUCCESS;
  const Eigen::Isometry3d T_stage_head = inst->trace.at(trace_time_s(*s, info->displayTime)).T_stage_head;
  for (int i = 0; i < 2; ++i) {
    Eigen::Isometry3d T_head_eye = Eigen::Isometry3d::Identity();
    T_head_eye.translation().x() = (i == 0 ? -kHalfIpdM : kHalfIpdM);
    views[i].pose = to_xr(T_stage_base.inverse() * T_stage_head * T_head_eye);
    views[i].fov = {-kHalfFovRad, kHalfFovRad, kHalfFovRad, -kHalfFovRad};
  }
  view_state->viewStateFlags = XR_VIEW_STATE_ORIENTATION_VALID_BIT | XR_VIEW_STATE_POSITION_VALID_BIT |
                               XR_VIEW_STATE_ORIENTATION_TRACKED_BIT | XR_VIEW_STATE_POSITION_TRACKED_BIT;
  return XR_SUCCESS;
}

// ---- swapchains: GL textures in the application's context (a headless session has none) ----------------

XRAPI_ATTR XrResult XRAPI_CALL GetOpenGLGraphicsRequirementsKHR(XrInstance instance, XrSystemId system,
                                                                XrGraphicsRequirementsOpenGLKHR* requirements) {
  std::lock_guard<std::mutex> lock(g_mutex);
  InstanceObj* inst = lookup(g_instances, instance);
  if (!inst) return XR_ERROR_HANDLE_INVALID;
  if (system != kSystemId) return XR_ERROR_SYSTEM_INVALID;
  CHECK_TYPE(requirements, XR_TYPE_GRAPHICS_REQUIREMENTS_OPENGL_KHR);
  // Texture storage, glGetTexImage and sRGB formats: GL 2.1; any later version works.
  requirements->minApiVersionSupported = XR_MAKE_VERSION(2, 1, 0);
  requirements->maxApiVersionSupported = XR_MAKE_VERSION(4, 6, 0);
  inst->gl_requirements_queried = true;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL EnumerateSwapchainFormats(XrSession session, uint32_t capacity, uint32_t* count, int64_t* formats) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  if (!s->gl) return two_call(capacity, count, formats, std::vector<int64_t>{});
  return two_call(capacity, count, formats, std::vector<int64_t>{kGlSrgb8Alpha8, kGlRgba8});  // preferred first
}

XRAPI_ATTR XrResult XRAPI_CALL CreateSwapchain(XrSession session, const XrSwapchainCreateInfo* info, XrSwapchain* swapchain) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_SWAPCHAIN_CREATE_INFO);
  if (swapchain == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  if (!s->gl) return XR_ERROR_SWAPCHAIN_FORMAT_UNSUPPORTED;  // headless: no formats at all
  constexpr XrSwapchainCreateFlags kKnownFlags =
      XR_SWAPCHAIN_CREATE_PROTECTED_CONTENT_BIT | XR_SWAPCHAIN_CREATE_STATIC_IMAGE_BIT;
  if (info->createFlags & ~kKnownFlags) return XR_ERROR_VALIDATION_FAILURE;
  if (info->createFlags & XR_SWAPCHAIN_CREATE_PROTECTED_CONTENT_BIT) return XR_ERROR_FEATURE_UNSUPPORTED;
  if (info->format != kGlSrgb8Alpha8 && info->format != kGlRgba8) return XR_ERROR_SWAPCHAIN_FORMAT_UNSUPPORTED;
  if (info->sampleCount != 1) return XR_ERROR_FEATURE_UNSUPPORTED;  // no multisampled textures to resolve
  if (info->width == 0 || info->height == 0 || info->width > kMaxImageSide || info->height > kMaxImageSide)
    return XR_ERROR_VALIDATION_FAILURE;
  if (info->faceCount != 1 || info->arraySize != 1 || info->mipCount != 1) return XR_ERROR_FEATURE_UNSUPPORTED;
  std::string error;
  const int images = (info->createFlags & XR_SWAPCHAIN_CREATE_STATIC_IMAGE_BIT) ? 1 : static_cast<int>(kSwapchainImages);
  std::vector<uint32_t> textures = s->gl->create_textures(images, info->format, info->width, info->height, &error);
  if (textures.empty()) {
    log_error("xrCreateSwapchain: " + error);
    return XR_ERROR_RUNTIME_FAILURE;
  }
  auto sc = std::make_unique<SwapchainObj>();
  sc->session = id_of(session);
  sc->format = info->format;
  sc->width = info->width;
  sc->height = info->height;
  sc->textures = std::move(textures);
  const uint64_t id = g_next_id++;
  g_swapchains.emplace(id, std::move(sc));
  *swapchain = handle_of<XrSwapchain>(id);
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL DestroySwapchain(XrSwapchain swapchain) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SwapchainObj* sc = lookup(g_swapchains, swapchain);
  if (!sc) return XR_ERROR_HANDLE_INVALID;
  g_sessions.at(sc->session)->gl->delete_textures(sc->textures);
  g_swapchains.erase(id_of(swapchain));
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL EnumerateSwapchainImages(XrSwapchain swapchain, uint32_t capacity, uint32_t* count,
                                                        XrSwapchainImageBaseHeader* images) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SwapchainObj* sc = lookup(g_swapchains, swapchain);
  if (!sc) return XR_ERROR_HANDLE_INVALID;
  if (count == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  *count = static_cast<uint32_t>(sc->textures.size());
  if (capacity == 0) return XR_SUCCESS;
  if (capacity < sc->textures.size()) return XR_ERROR_SIZE_INSUFFICIENT;
  if (images == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  auto* gl_images = reinterpret_cast<XrSwapchainImageOpenGLKHR*>(images);
  for (size_t i = 0; i < sc->textures.size(); ++i) {
    if (gl_images[i].type != XR_TYPE_SWAPCHAIN_IMAGE_OPENGL_KHR) return XR_ERROR_VALIDATION_FAILURE;
    gl_images[i].image = sc->textures[i];
  }
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL AcquireSwapchainImage(XrSwapchain swapchain, const XrSwapchainImageAcquireInfo* info,
                                                     uint32_t* index) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SwapchainObj* sc = lookup(g_swapchains, swapchain);
  if (!sc) return XR_ERROR_HANDLE_INVALID;
  if (info != nullptr && info->type != XR_TYPE_SWAPCHAIN_IMAGE_ACQUIRE_INFO) return XR_ERROR_VALIDATION_FAILURE;
  if (index == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  // Every image acquired and not yet released (a static swapchain: its one image, once).
  if (sc->acquired.size() >= sc->textures.size()) return XR_ERROR_CALL_ORDER_INVALID;
  if (sc->textures.size() == 1 && sc->last_released >= 0) return XR_ERROR_CALL_ORDER_INVALID;
  *index = sc->next_index;
  sc->acquired.push_back(sc->next_index);
  sc->next_index = (sc->next_index + 1) % static_cast<uint32_t>(sc->textures.size());
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL WaitSwapchainImage(XrSwapchain swapchain, const XrSwapchainImageWaitInfo* info) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SwapchainObj* sc = lookup(g_swapchains, swapchain);
  if (!sc) return XR_ERROR_HANDLE_INVALID;
  CHECK_TYPE(info, XR_TYPE_SWAPCHAIN_IMAGE_WAIT_INFO);
  if (sc->acquired.empty() || sc->front_waited) return XR_ERROR_CALL_ORDER_INVALID;
  sc->front_waited = true;  // the compositor never holds an image: ready at once, whatever the timeout
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL ReleaseSwapchainImage(XrSwapchain swapchain, const XrSwapchainImageReleaseInfo* info) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SwapchainObj* sc = lookup(g_swapchains, swapchain);
  if (!sc) return XR_ERROR_HANDLE_INVALID;
  if (info != nullptr && info->type != XR_TYPE_SWAPCHAIN_IMAGE_RELEASE_INFO) return XR_ERROR_VALIDATION_FAILURE;
  if (sc->acquired.empty() || !sc->front_waited) return XR_ERROR_CALL_ORDER_INVALID;
  sc->last_released = sc->acquired.front();
  sc->acquired.pop_front();
  sc->front_waited = false;
  return XR_SUCCESS;
}

// ---- paths --------------------------------------------------------------------------------------------------

XRAPI_ATTR XrResult XRAPI_CALL StringToPath(XrInstance instance, const char* path_string_in, XrPath* path) {
  std::lock_guard<std::mutex> lock(g_mutex);
  InstanceObj* inst = lookup(g_instances, instance);
  if (!inst) return XR_ERROR_HANDLE_INVALID;
  if (path_string_in == nullptr || path == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  const std::string s(path_string_in);
  if (s.size() >= XR_MAX_PATH_LENGTH || !well_formed_path(s)) return XR_ERROR_PATH_FORMAT_INVALID;
  *path = intern(*inst, s);
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL PathToString(XrInstance instance, XrPath path, uint32_t capacity, uint32_t* count, char* buffer) {
  std::lock_guard<std::mutex> lock(g_mutex);
  InstanceObj* inst = lookup(g_instances, instance);
  if (!inst) return XR_ERROR_HANDLE_INVALID;
  const std::string* s = path_string(*inst, path);
  if (!s) return XR_ERROR_PATH_INVALID;
  return two_call_string(capacity, count, buffer, *s);
}

// ---- actions ------------------------------------------------------------------------------------------------

XRAPI_ATTR XrResult XRAPI_CALL CreateActionSet(XrInstance instance, const XrActionSetCreateInfo* info, XrActionSet* out) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!lookup(g_instances, instance)) return XR_ERROR_HANDLE_INVALID;
  CHECK_TYPE(info, XR_TYPE_ACTION_SET_CREATE_INFO);
  if (out == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  if (!bounded(info->actionSetName, sizeof info->actionSetName) ||
      !bounded(info->localizedActionSetName, sizeof info->localizedActionSetName))
    return XR_ERROR_VALIDATION_FAILURE;
  const std::string name = info->actionSetName, localized = info->localizedActionSetName;
  if (name.empty()) return XR_ERROR_NAME_INVALID;
  if (!well_formed_name(name)) return XR_ERROR_PATH_FORMAT_INVALID;
  if (localized.empty()) return XR_ERROR_LOCALIZED_NAME_INVALID;
  for (const auto& [id, set] : g_action_sets) {
    if (set->instance != id_of(instance)) continue;
    if (set->name == name) return XR_ERROR_NAME_DUPLICATED;
    if (set->localized == localized) return XR_ERROR_LOCALIZED_NAME_DUPLICATED;
  }
  auto set = std::make_unique<ActionSetObj>();
  set->instance = id_of(instance);
  set->name = name;
  set->localized = localized;
  set->priority = info->priority;
  const uint64_t id = g_next_id++;
  g_action_sets.emplace(id, std::move(set));
  *out = handle_of<XrActionSet>(id);
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL DestroyActionSet(XrActionSet set) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!lookup(g_action_sets, set)) return XR_ERROR_HANDLE_INVALID;
  for (auto it = g_actions.begin(); it != g_actions.end();)
    it = it->second->action_set == id_of(set) ? g_actions.erase(it) : std::next(it);
  g_action_sets.erase(id_of(set));
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL CreateAction(XrActionSet set, const XrActionCreateInfo* info, XrAction* out) {
  std::lock_guard<std::mutex> lock(g_mutex);
  ActionSetObj* as = lookup(g_action_sets, set);
  if (!as) return XR_ERROR_HANDLE_INVALID;
  CHECK_TYPE(info, XR_TYPE_ACTION_CREATE_INFO);
  if (out == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  if (as->attached_session != 0) return XR_ERROR_ACTIONSETS_ALREADY_ATTACHED;
  if (!bounded(info->actionName, sizeof info->actionName) ||
      !bounded(info->localizedActionName, sizeof info->localizedActionName))
    return XR_ERROR_VALIDATION_FAILURE;
  const std::string name = info->actionName, localized = info->localizedActionName;
  if (name.empty()) return XR_ERROR_NAME_INVALID;
  if (!well_formed_name(name)) return XR_ERROR_PATH_FORMAT_INVALID;
  if (localized.empty()) return XR_ERROR_LOCALIZED_NAME_INVALID;
  switch (info->actionType) {
    case XR_ACTION_TYPE_BOOLEAN_INPUT: case XR_ACTION_TYPE_FLOAT_INPUT: case XR_ACTION_TYPE_VECTOR2F_INPUT:
    case XR_ACTION_TYPE_POSE_INPUT: case XR_ACTION_TYPE_VIBRATION_OUTPUT: break;
    default: return XR_ERROR_VALIDATION_FAILURE;
  }
  for (const auto& [id, a] : g_actions) {
    if (a->action_set != id_of(set)) continue;
    if (a->name == name) return XR_ERROR_NAME_DUPLICATED;
    if (a->localized == localized) return XR_ERROR_LOCALIZED_NAME_DUPLICATED;
  }
  InstanceObj& inst = *g_instances.at(as->instance);
  auto a = std::make_unique<ActionObj>();
  if (info->countSubactionPaths > 0 && info->subactionPaths == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  for (uint32_t i = 0; i < info->countSubactionPaths; ++i) {
    const std::string* p = path_string(inst, info->subactionPaths[i]);
    if (!p) return XR_ERROR_PATH_INVALID;
    if (!top_level_user_path(*p)) return XR_ERROR_PATH_UNSUPPORTED;
    if (std::find(a->subaction_paths.begin(), a->subaction_paths.end(), info->subactionPaths[i]) != a->subaction_paths.end())
      return XR_ERROR_PATH_UNSUPPORTED;
    a->subaction_paths.push_back(info->subactionPaths[i]);
  }
  a->instance = as->instance;
  a->action_set = id_of(set);
  a->name = name;
  a->localized = localized;
  a->type = info->actionType;
  const uint64_t id = g_next_id++;
  g_actions.emplace(id, std::move(a));
  *out = handle_of<XrAction>(id);
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL DestroyAction(XrAction action) {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!lookup(g_actions, action)) return XR_ERROR_HANDLE_INVALID;
  g_actions.erase(id_of(action));
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL SuggestInteractionProfileBindings(XrInstance instance,
                                                                 const XrInteractionProfileSuggestedBinding* info) {
  std::lock_guard<std::mutex> lock(g_mutex);
  InstanceObj* inst = lookup(g_instances, instance);
  if (!inst) return XR_ERROR_HANDLE_INVALID;
  CHECK_TYPE(info, XR_TYPE_INTERACTION_PROFILE_SUGGESTED_BINDING);
  if (info->countSuggestedBindings == 0 || info->suggestedBindings == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  const std::string* profile_path = path_string(*inst, info->interactionProfile);
  if (!profile_path) return XR_ERROR_PATH_INVALID;
  const InteractionProfile* profile = find_profile(*profile_path);
  if (!profile) return XR_ERROR_PATH_UNSUPPORTED;
  std::vector<std::pair<uint64_t, std::string>> bindings;
  for (uint32_t i = 0; i < info->countSuggestedBindings; ++i) {
    const XrActionSuggestedBinding& b = info->suggestedBindings[i];
    ActionObj* a = lookup(g_actions, b.action);
    if (!a || a->instance != id_of(instance)) return XR_ERROR_HANDLE_INVALID;
    if (g_action_sets.at(a->action_set)->attached_session != 0) return XR_ERROR_ACTIONSETS_ALREADY_ATTACHED;
    const std::string* binding = path_string(*inst, b.binding);
    if (!binding) return XR_ERROR_PATH_INVALID;
    if (!profile_accepts(*profile, *binding)) return XR_ERROR_PATH_UNSUPPORTED;
    bindings.emplace_back(id_of(b.action), *binding);
  }
  inst->suggested[*profile_path] = std::move(bindings);  // a later suggestion replaces the earlier one
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL AttachSessionActionSets(XrSession session, const XrSessionActionSetsAttachInfo* info) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_SESSION_ACTION_SETS_ATTACH_INFO);
  if (info->countActionSets == 0 || info->actionSets == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  if (s->attached) return XR_ERROR_ACTIONSETS_ALREADY_ATTACHED;
  for (uint32_t i = 0; i < info->countActionSets; ++i) {
    ActionSetObj* set = lookup(g_action_sets, info->actionSets[i]);
    if (!set || set->instance != s->instance) return XR_ERROR_HANDLE_INVALID;
  }
  s->attached = true;
  const auto suggested = inst->suggested.find(inst->options.profile);
  for (uint32_t i = 0; i < info->countActionSets; ++i) {
    const uint64_t set_id = id_of(info->actionSets[i]);
    g_action_sets.at(set_id)->attached_session = id_of(session);
    s->attached_sets.push_back(set_id);
    for (auto& [aid, a] : g_actions) {
      if (a->action_set != set_id) continue;
      a->bound_sources.clear();
      a->state.clear();
      if (suggested == inst->suggested.end()) continue;
      for (const auto& [bound_action, path] : suggested->second) {
        if (bound_action == aid) a->bound_sources.push_back(path);
      }
    }
  }
  if (suggested != inst->suggested.end()) {
    s->current_profile = intern(*inst, inst->options.profile);
    XrEventDataInteractionProfileChanged e{XR_TYPE_EVENT_DATA_INTERACTION_PROFILE_CHANGED};
    e.session = session;
    push_event(*inst, e);
  }
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL GetCurrentInteractionProfile(XrSession session, XrPath top_level,
                                                            XrInteractionProfileState* state) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(state, XR_TYPE_INTERACTION_PROFILE_STATE);
  if (!s->attached) return XR_ERROR_ACTIONSET_NOT_ATTACHED;
  const std::string* p = path_string(*inst, top_level);
  if (!p) return XR_ERROR_PATH_INVALID;
  if (!top_level_user_path(*p)) return XR_ERROR_PATH_UNSUPPORTED;
  const bool hand = (*p == "/user/hand/left" || *p == "/user/hand/right");
  state->interactionProfile = hand ? s->current_profile : XR_NULL_PATH;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL SyncActions(XrSession session, const XrActionsSyncInfo* info) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_ACTIONS_SYNC_INFO);
  if (info->countActiveActionSets > 0 && info->activeActionSets == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  std::vector<uint64_t> active;
  for (uint32_t i = 0; i < info->countActiveActionSets; ++i) {
    const XrActiveActionSet& aas = info->activeActionSets[i];
    ActionSetObj* set = lookup(g_action_sets, aas.actionSet);
    if (!set || set->instance != s->instance) return XR_ERROR_HANDLE_INVALID;
    if (set->attached_session != id_of(session)) return XR_ERROR_ACTIONSET_NOT_ATTACHED;
    if (aas.subactionPath != XR_NULL_PATH) {
      const std::string* p = path_string(*inst, aas.subactionPath);
      if (!p) return XR_ERROR_PATH_INVALID;
      if (!top_level_user_path(*p)) return XR_ERROR_PATH_UNSUPPORTED;
    }
    active.push_back(id_of(aas.actionSet));
  }
  const bool focused = s->state == XR_SESSION_STATE_FOCUSED;
  const XrTime now = now_time(*s);
  const TraceSample& sample = inst->trace.at(trace_time_s(*s, now));
  for (uint64_t set_id : s->attached_sets) {
    for (auto& [aid, a] : g_actions) {
      if (a->action_set != set_id) continue;
      std::vector<XrPath> filters{XR_NULL_PATH};
      filters.insert(filters.end(), a->subaction_paths.begin(), a->subaction_paths.end());
      for (XrPath f : filters) {
        InputState& st = a->state[f];
        const std::string* sub = path_string(*inst, f);
        bool bound = false;
        float value = 0.0f;
        for (const auto& src : a->bound_sources) {
          if (!source_under(src, sub)) continue;
          bound = true;
          value = std::max(value, source_value(*s, src, sample));
        }
        const bool was_active = st.active;
        st.active = focused && bound && action_set_active(*s, *a, active);
        if (!st.active) value = 0.0f;
        st.previous = st.value;
        st.changed = was_active && st.active && value != st.value;
        if (st.changed || !was_active) st.last_change = now;
        st.value = value;
      }
    }
  }
  return focused ? XR_SUCCESS : XR_SESSION_NOT_FOCUSED;
}

// The action behind a get-state call, checked against the session (the shared part of the four getters).
XrResult action_for_state(XrSession session, const XrActionStateGetInfo* info, XrActionType type, SessionObj** s_out,
                          ActionObj** a_out) {
  SessionObj* s = lookup(g_sessions, session);
  if (!s) return XR_ERROR_HANDLE_INVALID;
  CHECK_TYPE(info, XR_TYPE_ACTION_STATE_GET_INFO);
  ActionObj* a = lookup(g_actions, info->action);
  if (!a || a->instance != s->instance) return XR_ERROR_HANDLE_INVALID;
  if (a->type != type) return XR_ERROR_ACTION_TYPE_MISMATCH;
  if (g_action_sets.at(a->action_set)->attached_session != id_of(session)) return XR_ERROR_ACTIONSET_NOT_ATTACHED;
  if (info->subactionPath != XR_NULL_PATH &&
      std::find(a->subaction_paths.begin(), a->subaction_paths.end(), info->subactionPath) == a->subaction_paths.end())
    return XR_ERROR_PATH_UNSUPPORTED;
  *s_out = s;
  *a_out = a;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL GetActionStateBoolean(XrSession session, const XrActionStateGetInfo* info,
                                                     XrActionStateBoolean* state) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SessionObj* s;
  ActionObj* a;
  if (XrResult r = action_for_state(session, info, XR_ACTION_TYPE_BOOLEAN_INPUT, &s, &a); r != XR_SUCCESS) return r;
  CHECK_TYPE(state, XR_TYPE_ACTION_STATE_BOOLEAN);
  const InputState& st = a->state[info->subactionPath];
  state->isActive = st.active;
  state->currentState = st.value > 0.5f;
  state->changedSinceLastSync = st.active && ((st.value > 0.5f) != (st.previous > 0.5f)) && st.changed;
  state->lastChangeTime = st.last_change;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL GetActionStateFloat(XrSession session, const XrActionStateGetInfo* info,
                                                   XrActionStateFloat* state) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SessionObj* s;
  ActionObj* a;
  if (XrResult r = action_for_state(session, info, XR_ACTION_TYPE_FLOAT_INPUT, &s, &a); r != XR_SUCCESS) return r;
  CHECK_TYPE(state, XR_TYPE_ACTION_STATE_FLOAT);
  const InputState& st = a->state[info->subactionPath];
  state->isActive = st.active;
  state->currentState = st.value;
  state->changedSinceLastSync = st.changed;
  state->lastChangeTime = st.last_change;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL GetActionStateVector2f(XrSession session, const XrActionStateGetInfo* info,
                                                      XrActionStateVector2f* state) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SessionObj* s;
  ActionObj* a;
  if (XrResult r = action_for_state(session, info, XR_ACTION_TYPE_VECTOR2F_INPUT, &s, &a); r != XR_SUCCESS) return r;
  CHECK_TYPE(state, XR_TYPE_ACTION_STATE_VECTOR2F);
  const InputState& st = a->state[info->subactionPath];
  state->isActive = st.active;
  state->currentState = {0.0f, 0.0f};  // the simulated controller has no stick or pad
  state->changedSinceLastSync = XR_FALSE;
  state->lastChangeTime = st.last_change;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL GetActionStatePose(XrSession session, const XrActionStateGetInfo* info,
                                                  XrActionStatePose* state) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SessionObj* s;
  ActionObj* a;
  if (XrResult r = action_for_state(session, info, XR_ACTION_TYPE_POSE_INPUT, &s, &a); r != XR_SUCCESS) return r;
  CHECK_TYPE(state, XR_TYPE_ACTION_STATE_POSE);
  state->isActive = a->state[info->subactionPath].active;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL EnumerateBoundSourcesForAction(XrSession session, const XrBoundSourcesForActionEnumerateInfo* info,
                                                              uint32_t capacity, uint32_t* count, XrPath* sources) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_BOUND_SOURCES_FOR_ACTION_ENUMERATE_INFO);
  ActionObj* a = lookup(g_actions, info->action);
  if (!a || a->instance != s->instance) return XR_ERROR_HANDLE_INVALID;
  if (g_action_sets.at(a->action_set)->attached_session != id_of(session)) return XR_ERROR_ACTIONSET_NOT_ATTACHED;
  std::vector<XrPath> paths;
  for (const auto& src : a->bound_sources) paths.push_back(intern(*inst, src));
  return two_call(capacity, count, sources, paths);
}

XRAPI_ATTR XrResult XRAPI_CALL GetInputSourceLocalizedName(XrSession session, const XrInputSourceLocalizedNameGetInfo* info,
                                                           uint32_t capacity, uint32_t* count, char* buffer) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_INPUT_SOURCE_LOCALIZED_NAME_GET_INFO);
  if (info->whichComponents == 0) return XR_ERROR_VALIDATION_FAILURE;
  if (!s->attached) return XR_ERROR_ACTIONSET_NOT_ATTACHED;
  const std::string* p = path_string(*inst, info->sourcePath);
  if (!p) return XR_ERROR_PATH_INVALID;
  return two_call_string(capacity, count, buffer, localized_name(*p));
}

XRAPI_ATTR XrResult XRAPI_CALL ApplyHapticFeedback(XrSession session, const XrHapticActionInfo* info,
                                                   const XrHapticBaseHeader* feedback) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_HAPTIC_ACTION_INFO);
  CHECK_TYPE(feedback, XR_TYPE_HAPTIC_VIBRATION);
  ActionObj* a = lookup(g_actions, info->action);
  if (!a || a->instance != s->instance) return XR_ERROR_HANDLE_INVALID;
  if (a->type != XR_ACTION_TYPE_VIBRATION_OUTPUT) return XR_ERROR_ACTION_TYPE_MISMATCH;
  if (g_action_sets.at(a->action_set)->attached_session != id_of(session)) return XR_ERROR_ACTIONSET_NOT_ATTACHED;
  if (info->subactionPath != XR_NULL_PATH &&
      std::find(a->subaction_paths.begin(), a->subaction_paths.end(), info->subactionPath) == a->subaction_paths.end())
    return XR_ERROR_PATH_UNSUPPORTED;
  if (s->state != XR_SESSION_STATE_FOCUSED) return XR_SESSION_NOT_FOCUSED;
  const auto& v = *reinterpret_cast<const XrHapticVibration*>(feedback);
  const std::string* sub = path_string(*inst, info->subactionPath);
  for (const auto& src : a->bound_sources) {
    if (source_kind(src) != SourceKind::kHaptic || !source_under(src, sub)) continue;
    HapticRecord r{now_time(*s), a->name, src, v.duration, v.frequency, v.amplitude};
    inst->haptics.push_back(r);
    if (!inst->options.haptics_log.empty()) {
      std::ofstream log(inst->options.haptics_log, std::ios::app);
      log << "{\"time_ns\": " << r.time << ", \"trace_time_s\": " << trace_time_s(*s, r.time) << ", \"action\": \""
          << r.action << "\", \"output\": \"" << r.output << "\", \"duration_ns\": " << r.duration
          << ", \"frequency_hz\": " << r.frequency << ", \"amplitude\": " << r.amplitude << "}\n";
    }
  }
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL StopHapticFeedback(XrSession session, const XrHapticActionInfo* info) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  CHECK_TYPE(info, XR_TYPE_HAPTIC_ACTION_INFO);
  ActionObj* a = lookup(g_actions, info->action);
  if (!a || a->instance != s->instance) return XR_ERROR_HANDLE_INVALID;
  if (a->type != XR_ACTION_TYPE_VIBRATION_OUTPUT) return XR_ERROR_ACTION_TYPE_MISMATCH;
  if (g_action_sets.at(a->action_set)->attached_session != id_of(session)) return XR_ERROR_ACTIONSET_NOT_ATTACHED;
  return s->state == XR_SESSION_STATE_FOCUSED ? XR_SUCCESS : XR_SESSION_NOT_FOCUSED;
}

// ---- XR_EXT_conformance_automation -------------------------------------------------------------------------

// The session, and `top_level` / `source` checked: a hand, and a source path under it.
XrResult automation_target(XrSession session, XrPath top_level, XrPath source, SessionObj** s_out,
                           std::string* source_out) {
  SessionObj* s = lookup(g_sessions, session);
  if (!s) return XR_ERROR_HANDLE_INVALID;
  InstanceObj& inst = *g_instances.at(s->instance);
  const std::string* top = path_string(inst, top_level);
  const std::string* src = path_string(inst, source);
  if (!top || !src) return XR_ERROR_PATH_INVALID;
  if (*top != "/user/hand/left" && *top != "/user/hand/right") return XR_ERROR_PATH_UNSUPPORTED;
  if (src->rfind(*top + "/input/", 0) != 0) return XR_ERROR_PATH_UNSUPPORTED;
  *s_out = s;
  *source_out = *src;
  return XR_SUCCESS;
}

XRAPI_ATTR XrResult XRAPI_CALL SetInputDeviceActiveEXT(XrSession session, XrPath profile, XrPath top_level, XrBool32 active) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SESSION_OR_RETURN(session, s, inst);
  const std::string* p = path_string(*inst, profile);
  const std::string* top = path_string(*inst, top_level);
  if (!p || !top) return XR_ERROR_PATH_INVALID;
  if (!find_profile(*p)) return XR_ERROR_PATH_UNSUPPORTED;
  if (*top != "/user/hand/left" && *top != "/user/hand/right") return XR_ERROR_PATH_UNSUPPORTED;
  if (*top == "/user/hand/right") s->automation.active = active == XR_TRUE;  // the left hand is not simulated
  return XR_SUCCESS;
}

XrResult set_injected(XrSession session, XrPath top_level, XrPath source, float value) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SessionObj* s;
  std::string src;
  if (XrResult r = automation_target(session, top_level, source, &s, &src); r != XR_SUCCESS) return r;
  s->automation.values[src] = value;
  return XR_SUCCESS;
}
XRAPI_ATTR XrResult XRAPI_CALL SetInputDeviceStateBoolEXT(XrSession session, XrPath top, XrPath source, XrBool32 state) {
  return set_injected(session, top, source, state ? 1.0f : 0.0f);
}
XRAPI_ATTR XrResult XRAPI_CALL SetInputDeviceStateFloatEXT(XrSession session, XrPath top, XrPath source, float state) {
  if (!std::isfinite(state)) return XR_ERROR_VALIDATION_FAILURE;
  return set_injected(session, top, source, state);
}
XRAPI_ATTR XrResult XRAPI_CALL SetInputDeviceStateVector2fEXT(XrSession session, XrPath top, XrPath source, XrVector2f state) {
  // The simulated controller has no stick or pad to move: accepted and checked, read as zero.
  if (!std::isfinite(state.x) || !std::isfinite(state.y)) return XR_ERROR_VALIDATION_FAILURE;
  std::lock_guard<std::mutex> lock(g_mutex);
  SessionObj* s;
  std::string src;
  return automation_target(session, top, source, &s, &src);
}
XRAPI_ATTR XrResult XRAPI_CALL SetInputDeviceLocationEXT(XrSession session, XrPath top, XrPath source, XrSpace space,
                                                         XrPosef pose) {
  std::lock_guard<std::mutex> lock(g_mutex);
  SessionObj* s;
  std::string src;
  if (XrResult r = automation_target(session, top, source, &s, &src); r != XR_SUCCESS) return r;
  SpaceObj* sp = lookup(g_spaces, space);
  if (!sp || sp->session != id_of(session)) return XR_ERROR_HANDLE_INVALID;
  if (!pose_valid(pose)) return XR_ERROR_POSE_INVALID;
  s->automation.poses[src] = {id_of(space), from_xr(pose)};
  return XR_SUCCESS;
}

// ---- dispatch -------------------------------------------------------------------------------------------

struct Entry {
  PFN_xrVoidFunction fn;
  bool without_instance;    // may be looked up with XR_NULL_HANDLE
  bool automation = false;  // only with XR_EXT_conformance_automation enabled
  bool opengl = false;      // only with XR_KHR_opengl_enable enabled
};

const std::unordered_map<std::string, Entry>& entries() {
#define SIM_ENTRY(name, fn, global) {name, Entry{reinterpret_cast<PFN_xrVoidFunction>(fn), global}}
  static const std::unordered_map<std::string, Entry> table = {
      SIM_ENTRY("xrGetInstanceProcAddr", GetInstanceProcAddr, false),
      SIM_ENTRY("xrEnumerateApiLayerProperties", EnumerateApiLayerProperties, true),
      SIM_ENTRY("xrEnumerateInstanceExtensionProperties", EnumerateInstanceExtensionProperties, true),
      SIM_ENTRY("xrCreateInstance", CreateInstance, true),
      SIM_ENTRY("xrDestroyInstance", DestroyInstance, false),
      SIM_ENTRY("xrGetInstanceProperties", GetInstanceProperties, false),
      SIM_ENTRY("xrPollEvent", PollEvent, false),
      SIM_ENTRY("xrResultToString", ResultToString, false),
      SIM_ENTRY("xrStructureTypeToString", StructureTypeToString, false),
      SIM_ENTRY("xrGetSystem", GetSystem, false),
      SIM_ENTRY("xrGetSystemProperties", GetSystemProperties, false),
      SIM_ENTRY("xrEnumerateEnvironmentBlendModes", EnumerateEnvironmentBlendModes, false),
      SIM_ENTRY("xrCreateSession", CreateSession, false),
      SIM_ENTRY("xrDestroySession", DestroySession, false),
      SIM_ENTRY("xrEnumerateReferenceSpaces", EnumerateReferenceSpaces, false),
      SIM_ENTRY("xrCreateReferenceSpace", CreateReferenceSpace, false),
      SIM_ENTRY("xrGetReferenceSpaceBoundsRect", GetReferenceSpaceBoundsRect, false),
      SIM_ENTRY("xrCreateActionSpace", CreateActionSpace, false),
      SIM_ENTRY("xrLocateSpace", LocateSpace, false),
      SIM_ENTRY("xrDestroySpace", DestroySpace, false),
      SIM_ENTRY("xrEnumerateViewConfigurations", EnumerateViewConfigurations, false),
      SIM_ENTRY("xrGetViewConfigurationProperties", GetViewConfigurationProperties, false),
      SIM_ENTRY("xrEnumerateViewConfigurationViews", EnumerateViewConfigurationViews, false),
      SIM_ENTRY("xrEnumerateSwapchainFormats", EnumerateSwapchainFormats, false),
      SIM_ENTRY("xrCreateSwapchain", CreateSwapchain, false),
      SIM_ENTRY("xrDestroySwapchain", DestroySwapchain, false),
      SIM_ENTRY("xrEnumerateSwapchainImages", EnumerateSwapchainImages, false),
      SIM_ENTRY("xrAcquireSwapchainImage", AcquireSwapchainImage, false),
      SIM_ENTRY("xrWaitSwapchainImage", WaitSwapchainImage, false),
      SIM_ENTRY("xrReleaseSwapchainImage", ReleaseSwapchainImage, false),
      SIM_ENTRY("xrBeginSession", BeginSession, false),
      SIM_ENTRY("xrEndSession", EndSession, false),
      SIM_ENTRY("xrRequestExitSession", RequestExitSession, false),
      SIM_ENTRY("xrWaitFrame", WaitFrame, false),
      SIM_ENTRY("xrBeginFrame", BeginFrame, false),
      SIM_ENTRY("xrEndFrame", EndFrame, false),
      SIM_ENTRY("xrLocateViews", LocateViews, false),
      SIM_ENTRY("xrStringToPath", StringToPath, false),
      SIM_ENTRY("xrPathToString", PathToString, false),
      SIM_ENTRY("xrCreateActionSet", CreateActionSet, false),
      SIM_ENTRY("xrDestroyActionSet", DestroyActionSet, false),
      SIM_ENTRY("xrCreateAction", CreateAction, false),
      SIM_ENTRY("xrDestroyAction", DestroyAction, false),
      SIM_ENTRY("xrSuggestInteractionProfileBindings", SuggestInteractionProfileBindings, false),
      SIM_ENTRY("xrAttachSessionActionSets", AttachSessionActionSets, false),
      SIM_ENTRY("xrGetCurrentInteractionProfile", GetCurrentInteractionProfile, false),
      SIM_ENTRY("xrGetActionStateBoolean", GetActionStateBoolean, false),
      SIM_ENTRY("xrGetActionStateFloat", GetActionStateFloat, false),
      SIM_ENTRY("xrGetActionStateVector2f", GetActionStateVector2f, false),
      SIM_ENTRY("xrGetActionStatePose", GetActionStatePose, false),
      SIM_ENTRY("xrSyncActions", SyncActions, false),
      SIM_ENTRY("xrEnumerateBoundSourcesForAction", EnumerateBoundSourcesForAction, false),
      SIM_ENTRY("xrGetInputSourceLocalizedName", GetInputSourceLocalizedName, false),
      SIM_ENTRY("xrApplyHapticFeedback", ApplyHapticFeedback, false),
      SIM_ENTRY("xrStopHapticFeedback", StopHapticFeedback, false),
      {"xrGetOpenGLGraphicsRequirementsKHR",
       Entry{reinterpret_cast<PFN_xrVoidFunction>(GetOpenGLGraphicsRequirementsKHR), false, false, true}},
      {"xrSetInputDeviceActiveEXT", Entry{reinterpret_cast<PFN_xrVoidFunction>(SetInputDeviceActiveEXT), false, true}},
      {"xrSetInputDeviceStateBoolEXT", Entry{reinterpret_cast<PFN_xrVoidFunction>(SetInputDeviceStateBoolEXT), false, true}},
      {"xrSetInputDeviceStateFloatEXT", Entry{reinterpret_cast<PFN_xrVoidFunction>(SetInputDeviceStateFloatEXT), false, true}},
      {"xrSetInputDeviceStateVector2fEXT",
       Entry{reinterpret_cast<PFN_xrVoidFunction>(SetInputDeviceStateVector2fEXT), false, true}},
      {"xrSetInputDeviceLocationEXT", Entry{reinterpret_cast<PFN_xrVoidFunction>(SetInputDeviceLocationEXT), false, true}},
  };
#undef SIM_ENTRY
  return table;
}

XRAPI_ATTR XrResult XRAPI_CALL GetInstanceProcAddr(XrInstance instance, const char* name, PFN_xrVoidFunction* function) {
  if (function == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  *function = nullptr;
  if (name == nullptr) return XR_ERROR_VALIDATION_FAILURE;
  const auto& table = entries();
  const auto it = table.find(name);
  if (instance == XR_NULL_HANDLE) {
    if (it == table.end() || !it->second.without_instance) return XR_ERROR_HANDLE_INVALID;
    *function = it->second.fn;
    return XR_SUCCESS;
  }
  bool automation = false, opengl = false;
  {
    std::lock_guard<std::mutex> lock(g_mutex);
    InstanceObj* inst = lookup(g_instances, instance);
    if (!inst) return XR_ERROR_HANDLE_INVALID;
    automation = inst->automation;
    opengl = inst->opengl;
  }
  if (it == table.end() || (it->second.automation && !automation) || (it->second.opengl && !opengl))
    return XR_ERROR_FUNCTION_UNSUPPORTED;
  *function = it->second.fn;
  return XR_SUCCESS;
}

}  // namespace
}  // namespace spacevla::sim_headset

// The one exported symbol: the loader calls it once after loading the library from the manifest.
extern "C" SIM_EXPORT XRAPI_ATTR XrResult XRAPI_CALL xrNegotiateLoaderRuntimeInterface(
    const XrNegotiateLoaderInfo* loader_info, XrNegotiateRuntimeRequest* runtime_request) {
  if (loader_info == nullptr || runtime_request == nullptr) return XR_ERROR_INITIALIZATION_FAILED;
  if (loader_info->structType != XR_LOADER_INTERFACE_STRUCT_LOADER_INFO ||
      loader_info->structVersion != XR_LOADER_INFO_STRUCT_VERSION ||
      loader_info->structSize != sizeof(XrNegotiateLoaderInfo))
    return XR_ERROR_INITIALIZATION_FAILED;
  if (runtime_request->structType != XR_LOADER_INTERFACE_STRUCT_RUNTIME_REQUEST ||
      runtime_request->structVersion != XR_RUNTIME_INFO_STRUCT_VERSION ||
      runtime_request->structSize != sizeof(XrNegotiateRuntimeRequest))
    return XR_ERROR_INITIALIZATION_FAILED;
  if (loader_info->minInterfaceVersion > XR_CURRENT_LOADER_RUNTIME_VERSION ||
      loader_info->maxInterfaceVersion < XR_CURRENT_LOADER_RUNTIME_VERSION)
    return XR_ERROR_INITIALIZATION_FAILED;
  const XrVersion ours = XR_MAKE_VERSION(1, 0, XR_VERSION_PATCH(XR_CURRENT_API_VERSION));
  if (loader_info->minApiVersion > ours || XR_VERSION_MAJOR(loader_info->maxApiVersion) < 1)
    return XR_ERROR_INITIALIZATION_FAILED;
  runtime_request->runtimeInterfaceVersion = XR_CURRENT_LOADER_RUNTIME_VERSION;
  runtime_request->runtimeApiVersion = ours;
  runtime_request->getInstanceProcAddr = spacevla::sim_headset::GetInstanceProcAddr;
  return XR_SUCCESS;
}
