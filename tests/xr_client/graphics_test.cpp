// The XR client's OpenGL session end to end: the application shows the anchor server's scene in the
// simulated headset (MuJoCo per eye, the ray, the hit point, the anchors), submits it as a projection
// layer from GL swapchains, and the headset saves what it showed (SIM_HEADSET_CAPTURE_DIR). Through the
// real loader, with the real anchor_server binary: the Xlib (GLX) binding with the spacevla_xr binary
// under Xvfb and the Khronos core validation layer; the EGL binding (XR_MNDX_egl_enable) in process
// WITHOUT the layer: Debian's layer (1.0.20) is built without XR_USE_PLATFORM_EGL, so it rejects
// XrGraphicsBindingEGLMNDX as an unknown structure in xrCreateSession's next chain (and fails the call).
//
// The pictures are checked where an independent pinhole projection of the headset's left eye puts the
// anchors: green where the grasp anchor is (from the first select on), blue where the place anchor is
// (only after the second select), the table's brown where the table is.
#include <gtest/gtest.h>
#include <openxr/openxr.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <sstream>

#include "anchor_server/test_support.hpp"
#include "gl_display.hpp"
#include "spacevla/xr_client/app.hpp"
#include "xr_test_support.hpp"

namespace {

namespace at = spacevla::anchor_server::testing;
namespace v1 = spacevla::v1;
namespace fs = std::filesystem;
using namespace spacevla::xr_client;
using namespace spacevla::xr_client::testing;
using Eigen::Vector3d;

constexpr int kEye = 256;  // SIM_HEADSET_EYE_SIZE: small, so the CPU renders it quickly
const Vector3d kHandleOrigin{0.5, 0.0, 0.05}, kHandleDir{-1, 0, 0};
const Vector3d kTableOrigin{0.5, -0.5, 0.4};
const Vector3d kPlaceSpot{0.22, -0.1, 0.0};
const Vector3d kHandleWorld{0.175, 0.0, 0.05};  // the mug at (0.1, 0, 0), its handle point (0.075, 0, 0.05)
const Vector3d kTableSpot{-0.05, -0.15, 0.0};   // bare table top, away from the objects and the rays

// The user's head: 0.6 m in front of the mug (world -y) at 0.85 m, looking down 53.13 deg at it. In
// STAGE (default T_world_stage: floor 0.75 m below the world origin, stage -z = world +y).
Eigen::Isometry3d T_stage_head() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Vector3d(0.1, 1.6, 0.6);
  T.linear() = Eigen::AngleAxisd(-std::atan2(0.8, 0.6), Vector3d::UnitX()).toRotationMatrix();
  return T;
}

// The left eye's pixel of a world point: the headset's eye 32 mm left of the head, 90 x 90 deg fov,
// square kEye image; written out here, independent of the application's camera code.
cv::Point2d left_eye_pixel(const Eigen::Isometry3d& T_world_stage, const Vector3d& p_world) {
  Eigen::Isometry3d T_stage_eye = T_stage_head();
  T_stage_eye.translation() += T_stage_eye.linear() * Vector3d(-0.032, 0, 0);
  const Vector3d p = (T_world_stage * T_stage_eye).inverse() * p_world;  // x right, y up, -z forward
  const double forward = -p.z();
  const double f = (kEye / 2.0) / std::tan(0.785398);
  return {f * p.x() / forward + kEye / 2.0 - 0.5, -f * p.y() / forward + kEye / 2.0 - 0.5};
}

// Mean RGB of the 5x5 pixels around `c` of the left-eye half of a side-by-side capture.
cv::Vec3d mean_rgb(const cv::Mat& bgr, cv::Point2d c) {
  const cv::Rect box(static_cast<int>(std::lround(c.x)) - 2, static_cast<int>(std::lround(c.y)) - 2, 5, 5);
  const cv::Scalar m = cv::mean(bgr(box));
  return {m[2], m[1], m[0]};
}

struct Capture {
  std::string file;
  double trace_time_s;
};

std::vector<Capture> captures(const std::string& dir) {
  std::vector<Capture> out;
  std::istringstream lines(slurp(dir + "/captures.jsonl"));
  for (std::string line; std::getline(lines, line);) {
    const auto f = line.find("\"file\": \"") + 9;
    const auto t = line.find("\"trace_time_s\": ") + 16;
    out.push_back({dir + "/" + line.substr(f, line.find('"', f) - f), std::atof(line.c_str() + t)});
  }
  return out;
}

class GraphicsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = std::make_unique<AnchorServerProcess>(dir_.file("anchors.db"));
    stub_ = v1::AnchorService::NewStub(grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials()));
    v1::Scene scene;
    at::Ctx ctx;
    const grpc::Status s = stub_->CreateScene(&ctx, at::standard_scene_request("xr"), &scene);
    ASSERT_TRUE(s.ok()) << s.error_message();
    TraceBuilder t(AppOptions{}.T_world_stage);
    t.head(T_stage_head());
    t.aim(0.0, kHandleOrigin, kHandleDir);
    t.select_at(0.1, kHandleOrigin, kHandleDir);
    t.aim(0.45, kTableOrigin, (kPlaceSpot - kTableOrigin).normalized());
    t.select_at(0.5, kTableOrigin, (kPlaceSpot - kTableOrigin).normalized());
    t.aim(0.9, kTableOrigin, (kPlaceSpot - kTableOrigin).normalized());
    t.write(dir_.file("trace.txt"));
    headset_ = {{"SIM_HEADSET_TRACE", dir_.file("trace.txt")},
                {"SIM_HEADSET_CAPTURE_DIR", capture_dir()},
                {"SIM_HEADSET_EYE_SIZE", std::to_string(kEye) + "x" + std::to_string(kEye)}};
    set_xr_env(dir_.file("validation.txt"), headset_);
  }
  void TearDown() override {
    if (!validated_) return;
    const std::string report = slurp(dir_.file("validation.txt"));
    EXPECT_EQ(report.find("VALID_ERROR"), std::string::npos) << report;
  }
  std::string capture_dir() const { return dir_.file("headset"); }

  // The two select frames: the grasp anchor shown (and no place anchor yet), then both.
  void expect_the_headset_showed_the_anchors() {
    const std::vector<Capture> shots = captures(capture_dir());
    ASSERT_EQ(shots.size(), 2u) << slurp(capture_dir() + "/captures.jsonl");
    const Eigen::Isometry3d T_world_stage = AppOptions{}.T_world_stage;
    const cv::Point2d grasp_px = left_eye_pixel(T_world_stage, kHandleWorld);
    const cv::Point2d place_px = left_eye_pixel(T_world_stage, kPlaceSpot);
    const cv::Point2d table_px = left_eye_pixel(T_world_stage, kTableSpot);
    for (const cv::Point2d& p : {grasp_px, place_px, table_px}) {
      ASSERT_TRUE(p.x > 4 && p.y > 4 && p.x < kEye - 5 && p.y < kEye - 5) << p;  // the geometry sees them all
    }
    std::vector<cv::Mat> images;
    for (const Capture& c : shots) {
      images.push_back(cv::imread(c.file, cv::IMREAD_COLOR));
      ASSERT_EQ(images.back().cols, 2 * kEye) << c.file;  // left eye | right eye
      ASSERT_EQ(images.back().rows, kEye) << c.file;
    }
    EXPECT_NEAR(shots[0].trace_time_s, 0.2, 0.02);  // the frames in which select went down
    EXPECT_NEAR(shots[1].trace_time_s, 0.6, 0.02);
    auto green = [](const cv::Vec3d& c) { return c[1] > c[0] + 60 && c[1] > c[2] + 60; };
    auto blue = [](const cv::Vec3d& c) { return c[2] > c[0] + 60 && c[2] > c[1] + 60; };
    const cv::Vec3d g0 = mean_rgb(images[0], grasp_px), p0 = mean_rgb(images[0], place_px);
    const cv::Vec3d g1 = mean_rgb(images[1], grasp_px), p1 = mean_rgb(images[1], place_px);
    const cv::Vec3d table = mean_rgb(images[0], table_px);
    EXPECT_TRUE(green(g0)) << "grasp anchor at " << grasp_px << " in the first capture: " << g0;
    EXPECT_FALSE(blue(p0)) << "no place anchor yet at " << place_px << ": " << p0;
    EXPECT_TRUE(green(g1)) << "grasp anchor still shown: " << g1;
    EXPECT_TRUE(blue(p1)) << "place anchor at " << place_px << " in the second capture: " << p1;
    // The table (brown: R > G > B), as MuJoCo lit it.
    EXPECT_GT(table[0], table[1] + 10) << table;
    EXPECT_GT(table[1], table[2] + 5) << table;
  }

  at::TempDir dir_;
  std::unique_ptr<AnchorServerProcess> server_;
  std::unique_ptr<v1::AnchorService::Stub> stub_;
  std::map<std::string, std::string> headset_;
  bool validated_ = true;
};

TEST_F(GraphicsTest, EglSessionShowsTheSceneRayAndAnchors) {
  ::unsetenv("XR_ENABLE_API_LAYERS");  // see the header comment: the layer cannot judge the EGL binding
  validated_ = false;
  AppOptions o;
  o.link.address = server_->address();
  o.link.scene_id = "xr";
  o.link.frame_deadline = std::chrono::seconds(20);
  o.link.edit_deadline = std::chrono::seconds(20);
  o.quiet = true;
  o.graphics = "opengl";
  o.gl_binding = "egl";
  int64_t rendered = 0;
  std::ostringstream out, err;
  XrClientApp app(o, out, err);
  app.on_frame = [&](const FrameReport& f) { rendered += f.rendered ? 1 : 0; };
  const RunResult r = app.run();
  ASSERT_EQ(r.exit_code, kExitOk) << out.str() << err.str();
  EXPECT_NE(r.graphics.find("opengl (EGL"), std::string::npos) << r.graphics;
  ASSERT_EQ(r.anchors.size(), 2u) << out.str() << err.str();
  EXPECT_GT(r.frames, 80);                 // 1 s of trace at 90 Hz
  EXPECT_EQ(r.frames_rendered, rendered);  // every focused frame submitted a layer
  EXPECT_GE(r.frames_rendered, r.frames - 3);
  expect_the_headset_showed_the_anchors();
}

TEST_F(GraphicsTest, XlibSessionUnderXvfbShowsTheSameThroughTheBinary) {
  Xvfb x;
  std::map<std::string, std::string> env = headset_;
  env["DISPLAY"] = x.display();
  Child app(SPACEVLA_XR_BIN, {"--server", server_->address(), "--scene", "xr", "--graphics", "opengl", "--gl-binding",
                              "xlib"},
            env);
  const int status = app.wait();
  const std::string out = app.read_stdout(), err = app.read_stderr();
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << out << err;
  EXPECT_NE(out.find("graphics: opengl (Xlib"), std::string::npos) << out;
  EXPECT_NE(out.find("headset view: 256x256 per eye, scene 'xr' (table, mug, pot)"), std::string::npos) << out;
  expect_the_headset_showed_the_anchors();
}

TEST_F(GraphicsTest, XlibWithoutAnXDisplaySaysHowToGetOne) {
  Child app(SPACEVLA_XR_BIN, {"--server", server_->address(), "--scene", "xr", "--graphics", "opengl", "--gl-binding",
                              "xlib"},
            headset_, {"DISPLAY"});
  const int status = app.wait();
  const std::string err = app.read_stderr();
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), kExitGraphicsFailed) << err;
  EXPECT_NE(err.find("set DISPLAY"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(capture_dir() + "/captures.jsonl"));
}

}  // namespace

// ---- the simulated headset's GL swapchains, called directly through the loader (no layer: some of
// these calls are invalid on purpose) ----------------------------------------------------------------

namespace {

class SwapchainTest : public ::testing::Test {
 protected:
  void SetUp() override {
    set_xr_env(dir_.file("validation.txt"), {{"SIM_HEADSET_CAPTURE_DIR", dir_.file("shots")},
                                            {"SIM_HEADSET_CAPTURE", "all"},
                                            {"SIM_HEADSET_EYE_SIZE", "64x32"}});
    ::unsetenv("XR_ENABLE_API_LAYERS");
    const char* ext[] = {"XR_KHR_opengl_enable", "XR_MNDX_egl_enable"};
    XrInstanceCreateInfo ci{XR_TYPE_INSTANCE_CREATE_INFO};
    std::snprintf(ci.applicationInfo.applicationName, sizeof ci.applicationInfo.applicationName, "swapchain_test");
    ci.applicationInfo.apiVersion = XR_MAKE_VERSION(1, 0, 0);
    ci.enabledExtensionCount = 2;
    ci.enabledExtensionNames = ext;
    ASSERT_EQ(xrCreateInstance(&ci, &instance_), XR_SUCCESS);
    XrSystemGetInfo gi{XR_TYPE_SYSTEM_GET_INFO};
    gi.formFactor = XR_FORM_FACTOR_HEAD_MOUNTED_DISPLAY;
    ASSERT_EQ(xrGetSystem(instance_, &gi, &system_), XR_SUCCESS);
    gl_ = XrGlContext::create(GlBindingKind::kEgl);
  }
  void TearDown() override {
    if (swapchain_) xrDestroySwapchain(swapchain_);
    if (session_) xrDestroySession(session_);
    if (instance_) xrDestroyInstance(instance_);
  }
  XrResult create_session() {
    XrSessionCreateInfo sci{XR_TYPE_SESSION_CREATE_INFO};
    sci.next = gl_->binding();
    sci.systemId = system_;
    return xrCreateSession(instance_, &sci, &session_);
  }
  void query_requirements() {
    PFN_xrVoidFunction fn = nullptr;
    ASSERT_EQ(xrGetInstanceProcAddr(instance_, "xrGetOpenGLGraphicsRequirementsKHR", &fn), XR_SUCCESS);
    struct Requirements {  // XrGraphicsRequirementsOpenGLKHR
      XrStructureType type;
      void* next;
      XrVersion min, max;
    } req{XR_TYPE_GRAPHICS_REQUIREMENTS_OPENGL_KHR, nullptr, 0, 0};
    using Get = XrResult(XRAPI_PTR*)(XrInstance, XrSystemId, Requirements*);
    ASSERT_EQ(reinterpret_cast<Get>(fn)(instance_, system_, &req), XR_SUCCESS);
    EXPECT_LE(req.min, XR_MAKE_VERSION(gl_->version_major(), gl_->version_minor(), 0));
  }

  at::TempDir dir_;
  XrInstance instance_ = XR_NULL_HANDLE;
  XrSystemId system_ = XR_NULL_SYSTEM_ID;
  XrSession session_ = XR_NULL_HANDLE;
  XrSwapchain swapchain_ = XR_NULL_HANDLE;
  std::unique_ptr<XrGlContext> gl_;
};

TEST_F(SwapchainTest, CycleLayersAndWhatTheHeadsetSaved) {
  // The spec's order: the graphics requirements before the session.
  EXPECT_EQ(create_session(), XR_ERROR_GRAPHICS_REQUIREMENTS_CALL_MISSING);
  query_requirements();
  ASSERT_EQ(create_session(), XR_SUCCESS);

  uint32_t n = 0;
  ASSERT_EQ(xrEnumerateSwapchainFormats(session_, 0, &n, nullptr), XR_SUCCESS);
  std::vector<int64_t> formats(n);
  ASSERT_EQ(xrEnumerateSwapchainFormats(session_, n, &n, formats.data()), XR_SUCCESS);
  ASSERT_EQ(formats, (std::vector<int64_t>{0x8C43, 0x8058}));  // GL_SRGB8_ALPHA8, GL_RGBA8
  XrSwapchainCreateInfo ci{XR_TYPE_SWAPCHAIN_CREATE_INFO};
  ci.usageFlags = XR_SWAPCHAIN_USAGE_COLOR_ATTACHMENT_BIT;
  ci.format = 0x1234;
  ci.sampleCount = 1;
  ci.width = 64;
  ci.height = 32;
  ci.faceCount = ci.arraySize = ci.mipCount = 1;
  EXPECT_EQ(xrCreateSwapchain(session_, &ci, &swapchain_), XR_ERROR_SWAPCHAIN_FORMAT_UNSUPPORTED);
  ci.format = 0x8058;
  ASSERT_EQ(xrCreateSwapchain(session_, &ci, &swapchain_), XR_SUCCESS);
  ASSERT_EQ(xrEnumerateSwapchainImages(swapchain_, 0, &n, nullptr), XR_SUCCESS);
  ASSERT_EQ(n, 3u);
  struct Image {  // XrSwapchainImageOpenGLKHR
    XrStructureType type;
    void* next;
    uint32_t image;
  };
  std::vector<Image> images(n, Image{XR_TYPE_SWAPCHAIN_IMAGE_OPENGL_KHR, nullptr, 0});
  ASSERT_EQ(xrEnumerateSwapchainImages(swapchain_, n, &n, reinterpret_cast<XrSwapchainImageBaseHeader*>(images.data())),
            XR_SUCCESS);
  for (const Image& im : images) EXPECT_NE(im.image, 0u);

  // Out of order: wait or release before an acquire.
  XrSwapchainImageWaitInfo wi{XR_TYPE_SWAPCHAIN_IMAGE_WAIT_INFO};
  wi.timeout = XR_INFINITE_DURATION;
  EXPECT_EQ(xrWaitSwapchainImage(swapchain_, &wi), XR_ERROR_CALL_ORDER_INVALID);
  EXPECT_EQ(xrReleaseSwapchainImage(swapchain_, nullptr), XR_ERROR_CALL_ORDER_INVALID);

  XrEventDataBuffer ev{XR_TYPE_EVENT_DATA_BUFFER};
  while (xrPollEvent(instance_, &ev) == XR_SUCCESS) ev = {XR_TYPE_EVENT_DATA_BUFFER};
  XrSessionBeginInfo bi{XR_TYPE_SESSION_BEGIN_INFO};
  bi.primaryViewConfigurationType = XR_VIEW_CONFIGURATION_TYPE_PRIMARY_STEREO;
  ASSERT_EQ(xrBeginSession(session_, &bi), XR_SUCCESS);
  XrReferenceSpaceCreateInfo rsci{XR_TYPE_REFERENCE_SPACE_CREATE_INFO};
  rsci.referenceSpaceType = XR_REFERENCE_SPACE_TYPE_STAGE;
  rsci.poseInReferenceSpace.orientation.w = 1.0f;
  XrSpace stage = XR_NULL_HANDLE;
  ASSERT_EQ(xrCreateReferenceSpace(session_, &rsci, &stage), XR_SUCCESS);
  XrFrameState fs{XR_TYPE_FRAME_STATE};
  ASSERT_EQ(xrWaitFrame(session_, nullptr, &fs), XR_SUCCESS);
  ASSERT_EQ(xrBeginFrame(session_, nullptr), XR_SUCCESS);

  // Both eyes in one image side by side: left half green on top / red below, right half blue.
  XrCompositionLayerProjectionView views[2] = {{XR_TYPE_COMPOSITION_LAYER_PROJECTION_VIEW},
                                               {XR_TYPE_COMPOSITION_LAYER_PROJECTION_VIEW}};
  for (int i = 0; i < 2; ++i) {
    views[i].pose.orientation.w = 1.0f;
    views[i].fov = {-0.5f, 0.5f, 0.5f, -0.5f};
    views[i].subImage.swapchain = swapchain_;
    views[i].subImage.imageRect = {{32 * i, 0}, {32, 32}};
  }
  XrCompositionLayerProjection layer{XR_TYPE_COMPOSITION_LAYER_PROJECTION};
  layer.space = stage;
  layer.viewCount = 2;
  layer.views = views;
  const XrCompositionLayerBaseHeader* layers[] = {reinterpret_cast<XrCompositionLayerBaseHeader*>(&layer)};
  XrFrameEndInfo ei{XR_TYPE_FRAME_END_INFO};
  ei.displayTime = fs.predictedDisplayTime;
  ei.environmentBlendMode = XR_ENVIRONMENT_BLEND_MODE_OPAQUE;
  ei.layerCount = 1;
  ei.layers = layers;
  EXPECT_EQ(xrEndFrame(session_, &ei), XR_ERROR_LAYER_INVALID);  // nothing released into the swapchain yet

  uint32_t index = 99;
  ASSERT_EQ(xrAcquireSwapchainImage(swapchain_, nullptr, &index), XR_SUCCESS);
  EXPECT_EQ(index, 0u);
  ASSERT_EQ(xrWaitSwapchainImage(swapchain_, &wi), XR_SUCCESS);
  cv::Mat3b rgb(32, 64, cv::Vec3b(0, 0, 255));
  rgb(cv::Rect(0, 0, 32, 32)).setTo(cv::Vec3b(255, 0, 0));
  rgb(cv::Rect(0, 0, 32, 8)).setTo(cv::Vec3b(0, 255, 0));
  cv::Mat3b scratch;
  upload_rgb_top_down(images[index].image, rgb, &scratch);
  ASSERT_EQ(xrReleaseSwapchainImage(swapchain_, nullptr), XR_SUCCESS);

  views[1].subImage.imageRect = {{40, 0}, {32, 32}};  // past the image's right edge
  EXPECT_EQ(xrEndFrame(session_, &ei), XR_ERROR_SWAPCHAIN_RECT_INVALID);
  views[1].subImage.imageRect = {{32, 0}, {32, 32}};
  ASSERT_EQ(xrEndFrame(session_, &ei), XR_SUCCESS);
  xrDestroySpace(stage);

  // What the headset showed, in image order (top row first), left eye | right eye.
  const std::vector<Capture> shots = captures(dir_.file("shots"));
  ASSERT_EQ(shots.size(), 1u);
  const cv::Mat bgr = cv::imread(shots[0].file, cv::IMREAD_COLOR);
  ASSERT_EQ(bgr.cols, 64);
  ASSERT_EQ(bgr.rows, 32);
  EXPECT_EQ(bgr.at<cv::Vec3b>(2, 5), cv::Vec3b(0, 255, 0));   // top of the left eye: green
  EXPECT_EQ(bgr.at<cv::Vec3b>(28, 5), cv::Vec3b(0, 0, 255));  // bottom: red (BGR)
  EXPECT_EQ(bgr.at<cv::Vec3b>(2, 50), cv::Vec3b(255, 0, 0));  // right eye: blue
}

TEST_F(SwapchainTest, ASessionWithoutABindingNeedsHeadlessEnabled) {
  // A session without a binding needs XR_MND_headless, which this instance did not enable.
  XrSessionCreateInfo sci{XR_TYPE_SESSION_CREATE_INFO};
  sci.systemId = system_;
  EXPECT_EQ(xrCreateSession(instance_, &sci, &session_), XR_ERROR_GRAPHICS_DEVICE_INVALID);
  session_ = XR_NULL_HANDLE;
}

}  // namespace
