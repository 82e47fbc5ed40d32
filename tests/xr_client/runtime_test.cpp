// The simulated headset as a runtime, through the real Khronos loader (XR_RUNTIME_JSON = the manifest
// the build generated): negotiation, properties, the session life cycle and its events, spaces and
// xrLocateSpace against the trace's poses, paths, actions and bindings, haptics, the frame loop, and the
// spec's error codes for bad handles, bad structure types and calls out of order. These calls go to the
// runtime without the validation layer (it would stop the invalid ones first), except the last test,
// which checks that the layer does report an invalid call (so the application tests' "no validation
// error" can fail).
#include <gtest/gtest.h>
#include <openxr/openxr.h>

#include <cmath>
#include <cstdio>
#include <cstring>

#include "anchor_server/test_support.hpp"
#include "xr_test_support.hpp"

namespace {

using spacevla::anchor_server::testing::TempDir;
using namespace spacevla::xr_client::testing;

class RuntimeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    trace_ = dir_.file("trace.txt");
    // Two samples: aim along stage -x, then lost tracking with select pressed at 0.5 s; ends at 1 s.
    std::ofstream(trace_) << "# test trace\n"
                             "0.0  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 0.70710678 0 0.70710678 0  0 0 1\n"
                             "0.5  0 1.7 0 1 0 0 0   0.3 1.2 -0.2 0.70710678 0 0.70710678 0  1 1 0\n"
                             "1.0  0 1.7 0 1 0 0 0   0.3 1.2 -0.2 0.70710678 0 0.70710678 0  0 0 1\n";
    set_xr_env(dir_.file("validation.txt"), {{"SIM_HEADSET_TRACE", trace_}, {"SIM_HEADSET_HAPTICS_LOG", dir_.file("haptics.jsonl")}});
    ::unsetenv("XR_ENABLE_API_LAYERS");
  }
  void TearDown() override {
    if (session_) xrDestroySession(session_);
    if (instance_) xrDestroyInstance(instance_);
  }

  XrResult create_instance(bool headless = true, bool automation = false) {
    std::vector<const char*> ext;
    if (headless) ext.push_back(XR_MND_HEADLESS_EXTENSION_NAME);
    if (automation) ext.push_back(XR_EXT_CONFORMANCE_AUTOMATION_EXTENSION_NAME);
    XrInstanceCreateInfo ci{XR_TYPE_INSTANCE_CREATE_INFO};
    std::snprintf(ci.applicationInfo.applicationName, sizeof ci.applicationInfo.applicationName, "runtime_test");
    ci.applicationInfo.apiVersion = XR_MAKE_VERSION(1, 0, 0);
    ci.enabledExtensionCount = static_cast<uint32_t>(ext.size());
    ci.enabledExtensionNames = ext.data();
    return xrCreateInstance(&ci, &instance_);
  }
  XrSystemId system() {
    XrSystemGetInfo gi{XR_TYPE_SYSTEM_GET_INFO};
    gi.formFactor = XR_FORM_FACTOR_HEAD_MOUNTED_DISPLAY;
    XrSystemId id = XR_NULL_SYSTEM_ID;
    EXPECT_EQ(xrGetSystem(instance_, &gi, &id), XR_SUCCESS);
    return id;
  }
  XrResult create_session() {
    XrSessionCreateInfo sci{XR_TYPE_SESSION_CREATE_INFO};
    sci.systemId = system();
    return xrCreateSession(instance_, &sci, &session_);
  }
  std::vector<XrSessionState> drain_states() {
    std::vector<XrSessionState> out;
    XrEventDataBuffer ev{XR_TYPE_EVENT_DATA_BUFFER};
    while (xrPollEvent(instance_, &ev) == XR_SUCCESS) {
      if (ev.type == XR_TYPE_EVENT_DATA_SESSION_STATE_CHANGED)
        out.push_back(reinterpret_cast<XrEventDataSessionStateChanged&>(ev).state);
      ev = {XR_TYPE_EVENT_DATA_BUFFER};
    }
    return out;
  }
  XrPath path(const char* s) {
    XrPath p = XR_NULL_PATH;
    EXPECT_EQ(xrStringToPath(instance_, s, &p), XR_SUCCESS) << s;
    return p;
  }
  void begin() {
    ASSERT_EQ(create_session(), XR_SUCCESS);
    ASSERT_EQ(drain_states(), (std::vector<XrSessionState>{XR_SESSION_STATE_IDLE, XR_SESSION_STATE_READY}));
    XrSessionBeginInfo bi{XR_TYPE_SESSION_BEGIN_INFO};
    bi.primaryViewConfigurationType = XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO;
    ASSERT_EQ(xrBeginSession(session_, &bi), XR_SUCCESS);
    ASSERT_EQ(drain_states(), (std::vector<XrSessionState>{XR_SESSION_STATE_SYNCHRONIZED, XR_SESSION_STATE_VISIBLE,
                                                            XR_SESSION_STATE_FOCUSED}));
  }
  XrFrameState wait_frame() {
    XrFrameState fs{XR_TYPE_FRAME_STATE};
    EXPECT_EQ(xrWaitFrame(session_, nullptr, &fs), XR_SUCCESS);
    return fs;
  }
  void run_frame() {
    const XrFrameState fs = wait_frame();
    ASSERT_EQ(xrBeginFrame(session_, nullptr), XR_SUCCESS);
    XrFrameEndInfo ei{XR_TYPE_FRAME_END_INFO};
    ei.displayTime = fs.predictedDisplayTime;
    ei.environmentBlendMode = XR_ENVIRONMENT_BLEND_MODE_OPAQUE;
    ASSERT_EQ(xrEndFrame(session_, &ei), XR_SUCCESS);
  }

  TempDir dir_;
  std::string trace_;
  XrInstance instance_ = XR_NULL_HANDLE;
  XrSession session_ = XR_NULL_HANDLE;
};

TEST_F(RuntimeTest, NegotiatesAndDescribesItself) {
  uint32_t n = 0;
  ASSERT_EQ(xrEnumerateInstanceExtensionProperties(nullptr, 0, &n, nullptr), XR_SUCCESS);
  std::vector<XrExtensionProperties> ext(n, {XR_TYPE_EXTENSION_PROPERTIES});
  ASSERT_EQ(xrEnumerateInstanceExtensionProperties(nullptr, n, &n, ext.data()), XR_SUCCESS);
  bool headless = false;
  for (auto& e : ext) headless |= std::string(e.extensionName) == XR_MND_HEADLESS_EXTENSION_NAME;
  EXPECT_TRUE(headless);

  ASSERT_EQ(create_instance(), XR_SUCCESS);
  XrInstanceProperties ip{XR_TYPE_INSTANCE_PROPERTIES};
  ASSERT_EQ(xrGetInstanceProperties(instance_, &ip), XR_SUCCESS);
  EXPECT_STREQ(ip.runtimeName, "SpaceVLA sim_headset");
  XrSystemProperties sp{XR_TYPE_SYSTEM_PROPERTIES};
  ASSERT_EQ(xrGetSystemProperties(instance_, system(), &sp), XR_SUCCESS);
  EXPECT_TRUE(sp.trackingProperties.positionTracking);
  EXPECT_EQ(xrGetSystemProperties(instance_, 77, &sp), XR_ERROR_SYSTEM_INVALID);

  // Two-call idiom: count first, too-small capacity refused with the count filled in.
  ASSERT_EQ(xrEnumerateViewConfigurationViews(instance_, system(), XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO, 0, &n, nullptr),
            XR_SUCCESS);
  EXPECT_EQ(n, 2u);
  XrViewConfigurationView one{XR_TYPE_VIEW_CONFIGURATION_VIEW};
  EXPECT_EQ(xrEnumerateViewConfigurationViews(instance_, system(), XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO, 1, &n, &one),
            XR_ERROR_SIZE_INSUFFICIENT);
  EXPECT_EQ(n, 2u);
  char buf[XR_MAX_RESULT_STRING_SIZE];
  ASSERT_EQ(xrResultToString(instance_, XR_ERROR_SESSION_NOT_STOPPING, buf), XR_SUCCESS);
  EXPECT_STREQ(buf, "XR_ERROR_SESSION_NOT_STOPPING");
  // A function the runtime does not have: unsupported, null pointer.
  PFN_xrVoidFunction fn = reinterpret_cast<PFN_xrVoidFunction>(&buf);
  EXPECT_EQ(xrGetInstanceProcAddr(instance_, "xrGetOpenGLGraphicsRequirementsKHR", &fn), XR_ERROR_FUNCTION_UNSUPPORTED);
  EXPECT_EQ(fn, nullptr);
}

TEST_F(RuntimeTest, AnyLoaderToolCanQueryIt) {
  // Khronos' own openxr_runtime_list (libopenxr-utils) enumerates and queries the runtime.
  Child tool("/usr/bin/openxr_runtime_list", {}, {{"XR_RUNTIME_JSON", SIM_HEADSET_MANIFEST}}, {"XR_ENABLE_API_LAYERS"});
  const int status = tool.wait();
  const std::string out = tool.read_stdout();
  ASSERT_TRUE(WIFEXITED(status)) << status;
  EXPECT_EQ(WEXITSTATUS(status), 0) << out << tool.read_stderr();
  EXPECT_NE(out.find("SpaceVLA simulated headset"), std::string::npos) << out;
  EXPECT_NE(out.find("XR_MND_headless"), std::string::npos) << out;
}

TEST_F(RuntimeTest, RejectsBadHandlesStructTypesAndCallOrder) {
  ASSERT_EQ(create_instance(), XR_SUCCESS);
  XrInstanceProperties ip{XR_TYPE_SYSTEM_PROPERTIES};  // wrong type
  EXPECT_EQ(xrGetInstanceProperties(instance_, &ip), XR_ERROR_VALIDATION_FAILURE);
  // A session without a graphics binding needs XR_MND_headless; this instance has it.
  ASSERT_EQ(create_session(), XR_SUCCESS);
  XrSession second = XR_NULL_HANDLE;
  XrSessionCreateInfo sci{XR_TYPE_SESSION_CREATE_INFO};
  sci.systemId = system();
  EXPECT_EQ(xrCreateSession(instance_, &sci, &second), XR_ERROR_LIMIT_REACHED);
  // Frame calls before the session runs, and out of order.
  XrFrameState fs{XR_TYPE_FRAME_STATE};
  EXPECT_EQ(xrWaitFrame(session_, nullptr, &fs), XR_ERROR_SESSION_NOT_RUNNING);
  EXPECT_EQ(xrEndSession(session_), XR_ERROR_SESSION_NOT_RUNNING);
  drain_states();
  XrSessionBeginInfo bi{XR_TYPE_SESSION_BEGIN_INFO};
  bi.primaryViewConfigurationType = XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO;
  ASSERT_EQ(xrBeginSession(session_, &bi), XR_SUCCESS);
  EXPECT_EQ(xrBeginSession(session_, &bi), XR_ERROR_SESSION_RUNNING);
  EXPECT_EQ(xrBeginFrame(session_, nullptr), XR_ERROR_CALL_ORDER_INVALID);
  XrFrameEndInfo ei{XR_TYPE_FRAME_END_INFO};
  ei.environmentBlendMode = XR_ENVIRONMENT_BLEND_MODE_OPAQUE;
  ei.displayTime = 1;
  EXPECT_EQ(xrEndFrame(session_, &ei), XR_ERROR_CALL_ORDER_INVALID);
  EXPECT_EQ(xrEndSession(session_), XR_ERROR_SESSION_NOT_STOPPING);
  fs = wait_frame();
  EXPECT_TRUE(fs.shouldRender);
  EXPECT_EQ(fs.predictedDisplayPeriod, 11'111'111);
  ASSERT_EQ(xrBeginFrame(session_, nullptr), XR_SUCCESS);
  ei.displayTime = fs.predictedDisplayTime;
  ei.environmentBlendMode = XR_ENVIRONMENT_BLEND_MODE_ADDITIVE;
  EXPECT_EQ(xrEndFrame(session_, &ei), XR_ERROR_ENVIRONMENT_BLEND_MODE_UNSUPPORTED);
  // Handles: forged and destroyed ones are refused, never dereferenced.
  XrSpace forged = reinterpret_cast<XrSpace>(static_cast<uintptr_t>(0xdead0000));
  XrSpaceLocation loc{XR_TYPE_SPACE_LOCATION};
  EXPECT_EQ(xrLocateSpace(forged, forged, fs.predictedDisplayTime, &loc), XR_ERROR_HANDLE_INVALID);
  XrReferenceSpaceCreateInfo rs{XR_TYPE_REFERENCE_SPACE_CREATE_INFO};
  rs.referenceSpaceType = XR_REFERENCE_SPACE_TYPE_STAGE;
  rs.poseInReferenceSpace.orientation = {0, 0, 0, 2};  // not unit
  XrSpace space = XR_NULL_HANDLE;
  EXPECT_EQ(xrCreateReferenceSpace(session_, &rs, &space), XR_ERROR_POSE_INVALID);
  rs.poseInReferenceSpace.orientation = {0, 0, 0, 1};
  rs.referenceSpaceType = XR_REFERENCE_SPACE_TYPE_UNBOUNDED_MSFT;
  EXPECT_EQ(xrCreateReferenceSpace(session_, &rs, &space), XR_ERROR_REFERENCE_SPACE_UNSUPPORTED);
  rs.referenceSpaceType = XR_REFERENCE_SPACE_TYPE_STAGE;
  ASSERT_EQ(xrCreateReferenceSpace(session_, &rs, &space), XR_SUCCESS);
  ASSERT_EQ(xrDestroySpace(space), XR_SUCCESS);
  EXPECT_EQ(xrDestroySpace(space), XR_ERROR_HANDLE_INVALID);
  // Paths.
  XrPath p;
  EXPECT_EQ(xrStringToPath(instance_, "/user/hand//right", &p), XR_ERROR_PATH_FORMAT_INVALID);
  EXPECT_EQ(xrStringToPath(instance_, "/User/hand", &p), XR_ERROR_PATH_FORMAT_INVALID);
  EXPECT_EQ(xrStringToPath(instance_, "/user/hand/", &p), XR_ERROR_PATH_FORMAT_INVALID);
  char out[XR_MAX_PATH_LENGTH];
  uint32_t n = 0;
  EXPECT_EQ(xrPathToString(instance_, 999999, sizeof out, &n, out), XR_ERROR_PATH_INVALID);
  ASSERT_EQ(xrPathToString(instance_, path("/user/hand/right"), sizeof out, &n, out), XR_SUCCESS);
  EXPECT_STREQ(out, "/user/hand/right");
  EXPECT_EQ(n, std::strlen("/user/hand/right") + 1);
}

TEST_F(RuntimeTest, NoHeadlessNoSession) {
  ASSERT_EQ(create_instance(/*headless=*/false), XR_SUCCESS);
  EXPECT_EQ(create_session(), XR_ERROR_GRAPHICS_DEVICE_INVALID);
  session_ = XR_NULL_HANDLE;
}

TEST_F(RuntimeTest, FailsSessionCreationOnRequest) {
  ::setenv("SIM_HEADSET_FAIL_CREATE_SESSION", "2", 1);
  ASSERT_EQ(create_instance(), XR_SUCCESS);
  EXPECT_EQ(create_session(), XR_ERROR_RUNTIME_FAILURE);
  EXPECT_EQ(create_session(), XR_ERROR_RUNTIME_FAILURE);
  EXPECT_EQ(create_session(), XR_SUCCESS);
}

TEST_F(RuntimeTest, MalformedTraceFailsInstanceCreationNamingTheLine) {
  std::ofstream(trace_, std::ios::trunc) << "# ok\n"
                                            "0.0  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 1 0 0 0  0 0 1\n"
                                            "0.1  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 1 0 0\n";
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(create_instance(), XR_ERROR_INITIALIZATION_FAILED);
  const std::string err = ::testing::internal::GetCapturedStderr();
  instance_ = XR_NULL_HANDLE;
  EXPECT_NE(err.find(trace_ + ":3: expected 18 values"), std::string::npos) << err;
  ::setenv("SIM_HEADSET_TRACE", dir_.file("missing.txt").c_str(), 1);
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(create_instance(), XR_ERROR_INITIALIZATION_FAILED);
  const std::string err2 = ::testing::internal::GetCapturedStderr();
  instance_ = XR_NULL_HANDLE;
  EXPECT_NE(err2.find("missing.txt:0: cannot open the trace file"), std::string::npos) << err2;
}

TEST_F(RuntimeTest, ActionsSpacesAndHapticsFollowTheTrace) {
  ASSERT_EQ(create_instance(), XR_SUCCESS);
  const XrPath right = path("/user/hand/right");
  XrActionSetCreateInfo asci{XR_TYPE_ACTION_SET_CREATE_INFO};
  std::strcpy(asci.actionSetName, "set");
  std::strcpy(asci.localizedActionSetName, "Set");
  XrActionSet set;
  ASSERT_EQ(xrCreateActionSet(instance_, &asci, &set), XR_SUCCESS);
  XrActionSet dup;
  EXPECT_EQ(xrCreateActionSet(instance_, &asci, &dup), XR_ERROR_NAME_DUPLICATED);
  auto action = [&](const char* name, XrActionType type) {
    XrActionCreateInfo aci{XR_TYPE_ACTION_CREATE_INFO};
    std::strcpy(aci.actionName, name);
    std::strcpy(aci.localizedActionName, name);
    aci.actionType = type;
    aci.countSubactionPaths = 1;
    aci.subactionPaths = &right;
    XrAction a = XR_NULL_HANDLE;
    EXPECT_EQ(xrCreateAction(set, &aci, &a), XR_SUCCESS) << name;
    return a;
  };
  XrAction aim = action("aim", XR_ACTION_TYPE_POSE_INPUT);
  XrAction select = action("select", XR_ACTION_TYPE_BOOLEAN_INPUT);
  XrAction buzz = action("buzz", XR_ACTION_TYPE_VIBRATION_OUTPUT);
  XrActionSuggestedBinding bad[] = {{select, path("/user/hand/right/input/trigger/value")}};
  XrInteractionProfileSuggestedBinding sb{XR_TYPE_INTERACTION_PROFILE_SUGGESTED_BINDING};
  sb.interactionProfile = path("/interaction_profiles/khr/simple_controller");
  sb.countSuggestedBindings = 1;
  sb.suggestedBindings = bad;  // simple_controller has no trigger
  EXPECT_EQ(xrSuggestInteractionProfileBindings(instance_, &sb), XR_ERROR_PATH_UNSUPPORTED);
  sb.interactionProfile = path("/interaction_profiles/acme/unknown");
  EXPECT_EQ(xrSuggestInteractionProfileBindings(instance_, &sb), XR_ERROR_PATH_UNSUPPORTED);
  XrActionSuggestedBinding good[] = {{aim, path("/user/hand/right/input/aim/pose")},
                                     {select, path("/user/hand/right/input/select/click")},
                                     {buzz, path("/user/hand/right/output/haptic")}};
  sb.interactionProfile = path("/interaction_profiles/khr/simple_controller");
  sb.countSuggestedBindings = 3;
  sb.suggestedBindings = good;
  ASSERT_EQ(xrSuggestInteractionProfileBindings(instance_, &sb), XR_SUCCESS);
  begin();
  XrActionStateGetInfo gi{XR_TYPE_ACTION_STATE_GET_INFO};
  gi.action = select;
  XrActionStateBoolean st{XR_TYPE_ACTION_STATE_BOOLEAN};
  EXPECT_EQ(xrGetActionStateBoolean(session_, &gi, &st), XR_ERROR_ACTIONSET_NOT_ATTACHED);
  XrActionSpaceCreateInfo aspci{XR_TYPE_ACTION_SPACE_CREATE_INFO};
  aspci.action = aim;
  aspci.subactionPath = right;
  aspci.poseInActionSpace.orientation.w = 1;
  XrSpace aim_space, stage;
  ASSERT_EQ(xrCreateActionSpace(session_, &aspci, &aim_space), XR_SUCCESS);
  XrReferenceSpaceCreateInfo rs{XR_TYPE_REFERENCE_SPACE_CREATE_INFO};
  rs.referenceSpaceType = XR_REFERENCE_SPACE_TYPE_STAGE;
  rs.poseInReferenceSpace.orientation.w = 1;
  ASSERT_EQ(xrCreateReferenceSpace(session_, &rs, &stage), XR_SUCCESS);
  XrSessionActionSetsAttachInfo attach{XR_TYPE_SESSION_ACTION_SETS_ATTACH_INFO};
  attach.countActionSets = 1;
  attach.actionSets = &set;
  ASSERT_EQ(xrAttachSessionActionSets(session_, &attach), XR_SUCCESS);
  EXPECT_EQ(xrAttachSessionActionSets(session_, &attach), XR_ERROR_ACTIONSETS_ALREADY_ATTACHED);
  EXPECT_EQ(xrSuggestInteractionProfileBindings(instance_, &sb), XR_ERROR_ACTIONSETS_ALREADY_ATTACHED);
  XrInteractionProfileState ps{XR_TYPE_INTERACTION_PROFILE_STATE};
  ASSERT_EQ(xrGetCurrentInteractionProfile(session_, right, &ps), XR_SUCCESS);
  EXPECT_EQ(ps.interactionProfile, path("/interaction_profiles/khr/simple_controller"));
  gi.action = aim;
  EXPECT_EQ(xrGetActionStateBoolean(session_, &gi, &st), XR_ERROR_ACTION_TYPE_MISMATCH);
  gi.action = select;

  XrActiveActionSet active{set, XR_NULL_PATH};
  XrActionsSyncInfo si{XR_TYPE_ACTIONS_SYNC_INFO};
  si.countActiveActionSets = 1;
  si.activeActionSets = &active;
  // Frame 0 (trace time 0): tracked, select up; the aim pose is the trace's, in STAGE.
  XrFrameState fs = wait_frame();
  ASSERT_EQ(xrSyncActions(session_, &si), XR_SUCCESS);
  ASSERT_EQ(xrGetActionStateBoolean(session_, &gi, &st), XR_SUCCESS);
  EXPECT_TRUE(st.isActive);
  EXPECT_FALSE(st.currentState);
  XrSpaceLocation loc{XR_TYPE_SPACE_LOCATION};
  ASSERT_EQ(xrLocateSpace(aim_space, stage, fs.predictedDisplayTime, &loc), XR_SUCCESS);
  EXPECT_EQ(loc.locationFlags & XR_SPACE_LOCATION_POSITION_VALID_BIT, XR_SPACE_LOCATION_POSITION_VALID_BIT);
  EXPECT_NEAR(loc.pose.position.x, 0.3, 1e-6);
  EXPECT_NEAR(loc.pose.position.y, 1.2, 1e-6);
  EXPECT_NEAR(loc.pose.position.z, -0.2, 1e-6);
  EXPECT_NEAR(loc.pose.orientation.y, 0.70710678, 1e-6);
  EXPECT_EQ(xrLocateSpace(aim_space, stage, 0, &loc), XR_ERROR_TIME_INVALID);
  // The view space is the head: 1.6 m up.
  rs.referenceSpaceType = XR_REFERENCE_SPACE_TYPE_VIEW;
  XrSpace view;
  ASSERT_EQ(xrCreateReferenceSpace(session_, &rs, &view), XR_SUCCESS);
  ASSERT_EQ(xrLocateSpace(view, stage, fs.predictedDisplayTime, &loc), XR_SUCCESS);
  EXPECT_NEAR(loc.pose.position.y, 1.6, 1e-6);
  ASSERT_EQ(xrBeginFrame(session_, nullptr), XR_SUCCESS);
  XrFrameEndInfo ei{XR_TYPE_FRAME_END_INFO};
  ei.displayTime = fs.predictedDisplayTime;
  ei.environmentBlendMode = XR_ENVIRONMENT_BLEND_MODE_OPAQUE;
  ASSERT_EQ(xrEndFrame(session_, &ei), XR_SUCCESS);
  // Haptics are recorded.
  XrHapticVibration v{XR_TYPE_HAPTIC_VIBRATION};
  v.amplitude = 0.5f;
  v.duration = 1000;
  XrHapticActionInfo hi{XR_TYPE_HAPTIC_ACTION_INFO};
  hi.action = buzz;
  ASSERT_EQ(xrApplyHapticFeedback(session_, &hi, reinterpret_cast<XrHapticBaseHeader*>(&v)), XR_SUCCESS);
  hi.action = select;
  EXPECT_EQ(xrApplyHapticFeedback(session_, &hi, reinterpret_cast<XrHapticBaseHeader*>(&v)), XR_ERROR_ACTION_TYPE_MISMATCH);
  const std::string log = slurp(dir_.file("haptics.jsonl"));
  EXPECT_NE(log.find("\"action\": \"buzz\""), std::string::npos) << log;
  EXPECT_NE(log.find("\"amplitude\": 0.5"), std::string::npos) << log;

  // Frame 46 (trace time 0.511 s; frame 45 is 5 ns short of 0.5 s): select down, tracking lost.
  for (int i = 1; i < 46; ++i) run_frame();
  fs = wait_frame();
  ASSERT_EQ(xrSyncActions(session_, &si), XR_SUCCESS);
  ASSERT_EQ(xrGetActionStateBoolean(session_, &gi, &st), XR_SUCCESS);
  EXPECT_TRUE(st.currentState);
  EXPECT_TRUE(st.changedSinceLastSync);
  ASSERT_EQ(xrLocateSpace(aim_space, stage, fs.predictedDisplayTime, &loc), XR_SUCCESS);
  EXPECT_EQ(loc.locationFlags, 0u);
  ASSERT_EQ(xrLocateSpace(view, stage, fs.predictedDisplayTime, &loc), XR_SUCCESS);
  EXPECT_NEAR(loc.pose.position.y, 1.7, 1e-6);
  ASSERT_EQ(xrBeginFrame(session_, nullptr), XR_SUCCESS);
  ei.displayTime = fs.predictedDisplayTime;
  ASSERT_EQ(xrEndFrame(session_, &ei), XR_SUCCESS);

  // After the trace's end (1 s) the headset asks to stop; ending the session then exits.
  for (int i = 47; i < 92; ++i) run_frame();
  EXPECT_EQ(drain_states(), (std::vector<XrSessionState>{XR_SESSION_STATE_VISIBLE, XR_SESSION_STATE_SYNCHRONIZED,
                                                          XR_SESSION_STATE_STOPPING}));
  fs = wait_frame();
  EXPECT_FALSE(fs.shouldRender);
  ASSERT_EQ(xrEndSession(session_), XR_SUCCESS);
  EXPECT_EQ(drain_states(), (std::vector<XrSessionState>{XR_SESSION_STATE_IDLE, XR_SESSION_STATE_EXITING}));
}

TEST_F(RuntimeTest, ConformanceAutomationInjectsButtonsAndPoses) {
  // Without the extension enabled its functions are not there.
  ASSERT_EQ(create_instance(), XR_SUCCESS);
  PFN_xrVoidFunction fn = nullptr;
  EXPECT_EQ(xrGetInstanceProcAddr(instance_, "xrSetInputDeviceActiveEXT", &fn), XR_ERROR_FUNCTION_UNSUPPORTED);
  ASSERT_EQ(xrDestroyInstance(instance_), XR_SUCCESS);
  instance_ = XR_NULL_HANDLE;

  ASSERT_EQ(create_instance(true, true), XR_SUCCESS);
  PFN_xrSetInputDeviceActiveEXT set_active = nullptr;
  PFN_xrSetInputDeviceStateBoolEXT set_bool = nullptr;
  PFN_xrSetInputDeviceLocationEXT set_location = nullptr;
  ASSERT_EQ(xrGetInstanceProcAddr(instance_, "xrSetInputDeviceActiveEXT", reinterpret_cast<PFN_xrVoidFunction*>(&set_active)), XR_SUCCESS);
  ASSERT_EQ(xrGetInstanceProcAddr(instance_, "xrSetInputDeviceStateBoolEXT", reinterpret_cast<PFN_xrVoidFunction*>(&set_bool)), XR_SUCCESS);
  ASSERT_EQ(xrGetInstanceProcAddr(instance_, "xrSetInputDeviceLocationEXT", reinterpret_cast<PFN_xrVoidFunction*>(&set_location)), XR_SUCCESS);
  const XrPath right = path("/user/hand/right");
  XrActionSetCreateInfo asci{XR_TYPE_ACTION_SET_CREATE_INFO};
  std::strcpy(asci.actionSetName, "set");
  std::strcpy(asci.localizedActionSetName, "Set");
  XrActionSet set;
  ASSERT_EQ(xrCreateActionSet(instance_, &asci, &set), XR_SUCCESS);
  XrAction aim, select;
  XrActionCreateInfo aci{XR_TYPE_ACTION_CREATE_INFO};
  aci.countSubactionPaths = 1;
  aci.subactionPaths = &right;
  std::strcpy(aci.actionName, "aim");
  std::strcpy(aci.localizedActionName, "Aim");
  aci.actionType = XR_ACTION_TYPE_POSE_INPUT;
  ASSERT_EQ(xrCreateAction(set, &aci, &aim), XR_SUCCESS);
  std::strcpy(aci.actionName, "select");
  std::strcpy(aci.localizedActionName, "Select");
  aci.actionType = XR_ACTION_TYPE_BOOLEAN_INPUT;
  ASSERT_EQ(xrCreateAction(set, &aci, &select), XR_SUCCESS);
  const XrPath select_src = path("/user/hand/right/input/select/click"), aim_src = path("/user/hand/right/input/aim/pose");
  XrActionSuggestedBinding b[] = {{aim, aim_src}, {select, select_src}};
  XrInteractionProfileSuggestedBinding sb{XR_TYPE_INTERACTION_PROFILE_SUGGESTED_BINDING};
  sb.interactionProfile = path("/interaction_profiles/khr/simple_controller");
  sb.countSuggestedBindings = 2;
  sb.suggestedBindings = b;
  ASSERT_EQ(xrSuggestInteractionProfileBindings(instance_, &sb), XR_SUCCESS);
  begin();
  XrSpace stage, aim_space;
  XrReferenceSpaceCreateInfo rs{XR_TYPE_REFERENCE_SPACE_CREATE_INFO};
  rs.referenceSpaceType = XR_REFERENCE_SPACE_TYPE_STAGE;
  rs.poseInReferenceSpace.orientation.w = 1;
  ASSERT_EQ(xrCreateReferenceSpace(session_, &rs, &stage), XR_SUCCESS);
  XrActionSpaceCreateInfo aspci{XR_TYPE_ACTION_SPACE_CREATE_INFO};
  aspci.action = aim;
  aspci.poseInActionSpace.orientation.w = 1;
  ASSERT_EQ(xrCreateActionSpace(session_, &aspci, &aim_space), XR_SUCCESS);
  XrSessionActionSetsAttachInfo attach{XR_TYPE_SESSION_ACTION_SETS_ATTACH_INFO};
  attach.countActionSets = 1;
  attach.actionSets = &set;
  ASSERT_EQ(xrAttachSessionActionSets(session_, &attach), XR_SUCCESS);

  EXPECT_EQ(set_active(session_, path("/interaction_profiles/acme/none"), right, XR_TRUE), XR_ERROR_PATH_UNSUPPORTED);
  ASSERT_EQ(set_active(session_, sb.interactionProfile, right, XR_TRUE), XR_SUCCESS);
  EXPECT_EQ(set_bool(session_, right, path("/user/hand/left/input/select/click"), XR_TRUE), XR_ERROR_PATH_UNSUPPORTED);
  ASSERT_EQ(set_bool(session_, right, select_src, XR_TRUE), XR_SUCCESS);
  XrPosef pose{{0, 0, 0, 1}, {1.0f, 2.0f, 3.0f}};
  ASSERT_EQ(set_location(session_, right, aim_src, stage, pose), XR_SUCCESS);
  pose.orientation.w = 3;
  EXPECT_EQ(set_location(session_, right, aim_src, stage, pose), XR_ERROR_POSE_INVALID);

  const XrFrameState fs = wait_frame();
  XrActiveActionSet active{set, XR_NULL_PATH};
  XrActionsSyncInfo si{XR_TYPE_ACTIONS_SYNC_INFO};
  si.countActiveActionSets = 1;
  si.activeActionSets = &active;
  ASSERT_EQ(xrSyncActions(session_, &si), XR_SUCCESS);
  XrActionStateGetInfo gi{XR_TYPE_ACTION_STATE_GET_INFO};
  gi.action = select;
  XrActionStateBoolean st{XR_TYPE_ACTION_STATE_BOOLEAN};
  ASSERT_EQ(xrGetActionStateBoolean(session_, &gi, &st), XR_SUCCESS);
  EXPECT_TRUE(st.isActive);
  EXPECT_TRUE(st.currentState);  // injected (the trace's select is up at t = 0)
  XrSpaceLocation loc{XR_TYPE_SPACE_LOCATION};
  ASSERT_EQ(xrLocateSpace(aim_space, stage, fs.predictedDisplayTime, &loc), XR_SUCCESS);
  EXPECT_NE(loc.locationFlags & XR_SPACE_LOCATION_POSITION_VALID_BIT, 0u);
  EXPECT_NEAR(loc.pose.position.x, 1.0, 1e-6);
  EXPECT_NEAR(loc.pose.position.y, 2.0, 1e-6);
  EXPECT_NEAR(loc.pose.position.z, 3.0, 1e-6);
}

TEST_F(RuntimeTest, CoreValidationLayerReportsAnInvalidCall) {
  // The application tests assert an empty validation report; here an invalid call must fill it.
  ::setenv("XR_ENABLE_API_LAYERS", "XR_APILAYER_LUNARG_core_validation", 1);
  ASSERT_EQ(create_instance(), XR_SUCCESS);
  XrSystemGetInfo gi{XR_TYPE_SYSTEM_PROPERTIES};  // wrong structure type
  gi.formFactor = XR_FORM_FACTOR_HEAD_MOUNTED_DISPLAY;
  XrSystemId id;
  EXPECT_EQ(xrGetSystem(instance_, &gi, &id), XR_ERROR_VALIDATION_FAILURE);
  xrDestroyInstance(instance_);
  instance_ = XR_NULL_HANDLE;
  const std::string report = slurp(dir_.file("validation.txt"));
  EXPECT_NE(report.find("VALID_ERROR"), std::string::npos) << report;
  EXPECT_NE(report.find("xrGetSystem"), std::string::npos) << report;
}

}  // namespace
