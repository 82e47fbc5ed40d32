// The XR client end to end: the application (in-process, and the spacevla_xr binary) + the simulated
// headset loaded by the real Khronos loader + the real anchor_server binary on loopback, with the
// Khronos core validation layer enabled; every test fails on any validation error it reports.
//
// The standard scene (tests/anchor_server/test_support.hpp): table top at z = 0, mug at (0.1, 0, 0)
// with its handle along +x (handle grasp point (0.075, 0, 0.05) in the mug's frame).
#include <gtest/gtest.h>

#include <sstream>

#include "anchor_server/test_support.hpp"
#include "spacevla/xr_client/app.hpp"
#include "xr_test_support.hpp"

namespace {

namespace at = spacevla::anchor_server::testing;
namespace v1 = spacevla::v1;
using namespace spacevla::xr_client;
using namespace spacevla::xr_client::testing;
using Eigen::Vector3d;

// Aim rays in the world.
const Vector3d kHandleOrigin{0.5, 0.0, 0.05}, kHandleDir{-1, 0, 0};            // straight at the handle
const Vector3d kTableOrigin{0.5, -0.5, 0.4};                                   // from the user's side, down
const Vector3d kPlaceSpot{0.22, -0.1, 0.0}, kOtherSpot{0.25, 0.12, 0.0};       // on the table top
const Vector3d kSkyOrigin{0.5, 0.0, 0.5}, kSkyDir{0, 0, 1};                    // hits nothing
const Vector3d kHandleInMug{0.075, 0.0, 0.05};
constexpr double kToleranceM = 0.002;

Vector3d toward(const Vector3d& from, const Vector3d& to) { return (to - from).normalized(); }
Vector3d translation_of(const v1::Anchor& a) {
  return {a.t_parent_anchor().translation().x(), a.t_parent_anchor().translation().y(),
          a.t_parent_anchor().translation().z()};
}
bool said(const RunResult& r, const std::string& needle) {
  for (const auto& m : r.messages) {
    if (m.find(needle) != std::string::npos) return true;
  }
  return false;
}
std::string all_messages(const RunResult& r) {
  std::string s;
  for (const auto& m : r.messages) s += "  " + m + "\n";
  return s;
}
int count_lines(const std::string& text) { return static_cast<int>(std::count(text.begin(), text.end(), '\n')); }

class AppTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = std::make_unique<AnchorServerProcess>(dir_.file("anchors.db"));
    connect();
    v1::Scene scene;
    at::Ctx ctx;
    const grpc::Status s = stub_->CreateScene(&ctx, at::standard_scene_request("xr"), &scene);
    ASSERT_TRUE(s.ok()) << s.error_message();
    set_xr_env(validation_file(), {{"SIM_HEADSET_TRACE", trace_file()}, {"SIM_HEADSET_HAPTICS_LOG", haptics_file()}});
  }
  void TearDown() override {
    // Core validation found nothing wrong with the application's OpenXR usage.
    const std::string report = slurp(validation_file());
    EXPECT_EQ(report.find("VALID_ERROR"), std::string::npos) << report;
  }

  void connect() {
    stub_ = v1::AnchorService::NewStub(grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials()));
  }
  std::string validation_file() const { return dir_.file("validation.txt"); }
  std::string trace_file() const { return dir_.file("trace.txt"); }
  std::string haptics_file() const { return dir_.file("haptics.jsonl"); }

  AppOptions options() const {
    AppOptions o;
    o.link.address = server_->address();
    o.link.scene_id = "xr";
    o.retry_delay = std::chrono::milliseconds(1);
    o.quiet = true;
    // A busy CI machine must not turn a slow reply into "server unavailable": only a server that is
    // really gone (connection refused) may count as one here.
    o.link.frame_deadline = std::chrono::seconds(20);
    o.link.edit_deadline = std::chrono::seconds(20);
    return o;
  }
  TraceBuilder trace() const { return TraceBuilder(options().T_world_stage); }

  // The standard session: select the handle, then the place spot.
  TraceBuilder& grasp_then_place(TraceBuilder& t) {
    t.aim(0.0, kHandleOrigin, kHandleDir);
    t.select_at(0.1, kHandleOrigin, kHandleDir);
    t.aim(0.45, kTableOrigin, toward(kTableOrigin, kPlaceSpot));
    return t.select_at(0.5, kTableOrigin, toward(kTableOrigin, kPlaceSpot));
  }

  std::vector<v1::Anchor> server_anchors() {
    v1::ListAnchorsRequest req;
    req.set_scene_id("xr");
    v1::ListAnchorsResponse resp;
    at::Ctx ctx;
    const grpc::Status s = stub_->ListAnchors(&ctx, req, &resp);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return {resp.anchors().begin(), resp.anchors().end()};
  }

  void expect_grasp_on_handle(const v1::Anchor& a) {
    EXPECT_EQ(a.kind(), v1::GRASP);
    EXPECT_EQ(a.parent_object_id(), "mug");
    EXPECT_LT((translation_of(a) - kHandleInMug).norm(), kToleranceM) << translation_of(a).transpose();
  }
  void expect_place_at(const v1::Anchor& a, const Vector3d& spot) {
    EXPECT_EQ(a.kind(), v1::PLACE);
    EXPECT_EQ(a.parent_object_id(), "table");  // the table's frame is the world's
    EXPECT_LT((translation_of(a) - spot).norm(), kToleranceM) << translation_of(a).transpose();
  }

  at::TempDir dir_;
  std::unique_ptr<AnchorServerProcess> server_;
  std::unique_ptr<v1::AnchorService::Stub> stub_;
};

TEST_F(AppTest, SelectsTheGraspOnTheHandleThenThePlaceOnTheTable) {
  TraceBuilder t = trace();
  grasp_then_place(t).aim(0.9, kSkyOrigin, kSkyDir);
  t.write(trace_file());
  std::ostringstream out, err;
  XrClientApp app(options(), out, err);
  const RunResult r = app.run();
  ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r);
  ASSERT_EQ(r.anchors.size(), 2u) << all_messages(r);
  expect_grasp_on_handle(r.anchors[0]);
  expect_place_at(r.anchors[1], kPlaceSpot);
  // The server holds exactly those two.
  const auto stored = server_anchors();
  ASSERT_EQ(stored.size(), 2u);
  std::set<std::string> ids{stored[0].anchor_id(), stored[1].anchor_id()};
  EXPECT_TRUE(ids.count(r.anchors[0].anchor_id()) && ids.count(r.anchors[1].anchor_id()));
  // Haptics: the ray starting on the mug, on the table, and the two placements, as the headset recorded.
  EXPECT_EQ(r.haptic_pulses, 4);
  EXPECT_EQ(count_lines(slurp(haptics_file())), 4) << slurp(haptics_file());
  // The session ran the whole trace (its last sample at 0.9 s: 81 frames at 90 Hz) and ended when the
  // headset asked.
  EXPECT_GE(r.frames, 81);
  EXPECT_LE(r.frames, 84);
  EXPECT_TRUE(said(r, "session state XR_SESSION_STATE_EXITING")) << all_messages(r);
  EXPECT_NE(out.str().find("grasp anchor " + r.anchors[0].anchor_id()), std::string::npos) << out.str();
  EXPECT_EQ(err.str(), "");
}

TEST_F(AppTest, UndoRemovesTheLastAnchor) {
  TraceBuilder t = trace();
  grasp_then_place(t);
  t.undo_at(0.9, kTableOrigin, toward(kTableOrigin, kPlaceSpot));
  t.aim(1.25, kTableOrigin, toward(kTableOrigin, kOtherSpot));
  t.select_at(1.3, kTableOrigin, toward(kTableOrigin, kOtherSpot));
  t.write(trace_file());
  std::ostringstream out, err;
  XrClientApp app(options(), out, err);
  const RunResult r = app.run();
  ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r);
  EXPECT_TRUE(said(r, "undo: removed the place anchor")) << all_messages(r);
  ASSERT_EQ(r.anchors.size(), 2u) << all_messages(r);
  expect_grasp_on_handle(r.anchors[0]);
  expect_place_at(r.anchors[1], kOtherSpot);
  const auto stored = server_anchors();
  ASSERT_EQ(stored.size(), 2u);
  for (const auto& a : stored) {
    if (a.kind() == v1::PLACE) expect_place_at(a, kOtherSpot);
  }
}

TEST_F(AppTest, LostTrackingPausesPointingAndRefusesSelects) {
  TraceBuilder t = trace();
  t.aim(0.0, kHandleOrigin, kHandleDir, false, false, /*tracked=*/false);
  t.aim(0.2, kHandleOrigin, kHandleDir, /*select=*/true, false, false);
  t.aim(0.3, kHandleOrigin, kHandleDir, false, false, false);
  t.aim(0.4, kHandleOrigin, kHandleDir);  // tracked again
  t.select_at(0.5, kHandleOrigin, kHandleDir);
  t.write(trace_file());
  std::ostringstream out, err;
  XrClientApp app(options(), out, err);
  int untracked_frames = 0;
  app.on_frame = [&](const FrameReport& f) {
    if (!f.tracked) {
      ++untracked_frames;
      EXPECT_FALSE(f.raycast_done);
    }
  };
  const RunResult r = app.run();
  ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r);
  EXPECT_GT(untracked_frames, 30);
  EXPECT_TRUE(said(r, "controller tracking lost")) << all_messages(r);
  EXPECT_TRUE(said(r, "select ignored: the controller is not tracked")) << all_messages(r);
  EXPECT_TRUE(said(r, "controller tracking back")) << all_messages(r);
  ASSERT_EQ(r.anchors.size(), 1u) << all_messages(r);
  expect_grasp_on_handle(r.anchors[0]);
  EXPECT_EQ(server_anchors().size(), 1u);
  EXPECT_NE(err.str().find("tracking lost"), std::string::npos) << err.str();
}

TEST_F(AppTest, ATraceThatNeverSelectsMakesNoAnchors) {
  TraceBuilder t = trace();
  t.aim(0.0, kHandleOrigin, kHandleDir);
  t.aim(0.3, kTableOrigin, toward(kTableOrigin, kPlaceSpot));
  t.aim(0.6, kSkyOrigin, kSkyDir);
  t.aim(0.9, kSkyOrigin, kSkyDir);
  t.write(trace_file());
  std::ostringstream out, err;
  XrClientApp app(options(), out, err);
  int hits = 0;
  app.on_frame = [&](const FrameReport& f) { hits += f.hit ? 1 : 0; };
  const RunResult r = app.run();
  ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r);
  EXPECT_TRUE(r.anchors.empty());
  EXPECT_TRUE(server_anchors().empty());
  EXPECT_GT(hits, 40);           // the mug, then the table
  EXPECT_EQ(r.haptic_pulses, 2);  // the ray started hitting the mug, then the table
  EXPECT_GT(r.frames, 80);
}

TEST_F(AppTest, RetriesARuntimeThatFailsSessionCreation) {
  TraceBuilder t = trace();
  grasp_then_place(t);
  t.write(trace_file());
  ::setenv("SIM_HEADSET_FAIL_CREATE_SESSION", "2", 1);
  std::ostringstream out, err;
  XrClientApp app(options(), out, err);
  const RunResult r = app.run();
  ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r);
  EXPECT_EQ(r.session_attempts, 3);
  EXPECT_NE(err.str().find("xrCreateSession failed (XR_ERROR_RUNTIME_FAILURE), attempt 1 of 5; retrying"),
            std::string::npos)
      << err.str();
  EXPECT_EQ(r.anchors.size(), 2u);
}

TEST_F(AppTest, GivesUpCleanlyWhenSessionCreationKeepsFailing) {
  TraceBuilder t = trace();
  grasp_then_place(t);
  t.write(trace_file());
  ::setenv("SIM_HEADSET_FAIL_CREATE_SESSION", "100", 1);
  AppOptions o = options();
  o.session_attempts = 3;
  std::ostringstream out, err;
  XrClientApp app(o, out, err);
  const RunResult r = app.run();
  EXPECT_EQ(r.exit_code, kExitSessionFailed);
  EXPECT_EQ(r.session_attempts, 3);
  EXPECT_NE(err.str().find("xrCreateSession failed 3 times (last: XR_ERROR_RUNTIME_FAILURE); giving up"),
            std::string::npos)
      << err.str();
  EXPECT_TRUE(server_anchors().empty());
}

TEST_F(AppTest, SurvivesTheAnchorServerGoingAwayAndComingBack) {
  TraceBuilder t = trace();
  t.aim(0.0, kHandleOrigin, kHandleDir);
  t.select_at(0.1, kHandleOrigin, kHandleDir);                              // grasp, server up
  t.aim(0.45, kTableOrigin, toward(kTableOrigin, kPlaceSpot));
  t.select_at(0.5, kTableOrigin, toward(kTableOrigin, kPlaceSpot));         // refused: server down
  t.select_at(1.0, kTableOrigin, toward(kTableOrigin, kPlaceSpot));         // place, server back
  t.write(trace_file());
  const int port = server_->port();
  const std::string db = dir_.file("anchors.db");
  std::ostringstream out, err;
  XrClientApp app(options(), out, err);
  std::string grasp_id;
  bool killed = false, restarted = false;
  app.on_frame = [&](const FrameReport& f) {
    const double t_s = static_cast<double>(f.frame) / 90.0;
    if (!killed && t_s >= 0.4) {
      killed = true;
      const auto stored = server_anchors();
      ASSERT_EQ(stored.size(), 1u);
      grasp_id = stored[0].anchor_id();
      // The watch stream delivers asynchronously: wait until the app's view holds the grasp anchor.
      ASSERT_TRUE(app.link().wait_watched(grasp_id, true, std::chrono::seconds(20)));
      server_->kill9();
      // The watch stream sees the server go before the next frame casts.
      ASSERT_TRUE(app.link().wait_watched(grasp_id, false, std::chrono::seconds(20)));
    }
    if (killed && !restarted && t_s >= 0.8) {
      restarted = true;
      server_ = std::make_unique<AnchorServerProcess>(db, port);
      // Reconnected once the watch stream's snapshot (read from the persisted store) is back.
      ASSERT_TRUE(app.link().wait_watched(grasp_id, true, std::chrono::seconds(20)));
    }
  };
  const RunResult r = app.run();
  ASSERT_TRUE(restarted);
  ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r);
  EXPECT_TRUE(said(r, "anchor server at " + server_->address() + " unavailable")) << all_messages(r);
  EXPECT_TRUE(said(r, "select ignored: the anchor server is unavailable")) << all_messages(r);
  EXPECT_TRUE(said(r, "is back")) << all_messages(r);
  ASSERT_EQ(r.anchors.size(), 2u) << all_messages(r);
  expect_grasp_on_handle(r.anchors[0]);
  EXPECT_EQ(r.anchors[0].anchor_id(), grasp_id);
  expect_place_at(r.anchors[1], kPlaceSpot);
  connect();
  EXPECT_EQ(server_anchors().size(), 2u);
}

TEST_F(AppTest, ShowsAnchorsOtherClientsCreate) {
  TraceBuilder t = trace();
  t.aim(0.0, kSkyOrigin, kSkyDir);
  t.aim(0.6, kSkyOrigin, kSkyDir);
  t.write(trace_file());
  std::ostringstream out, err;
  XrClientApp app(options(), out, err);
  v1::Anchor other;
  app.on_frame = [&](const FrameReport& f) {
    if (f.frame != 10) return;
    v1::CreateAnchorRequest req;
    req.set_scene_id("xr");
    req.set_kind(v1::PLACE);
    req.set_author("desktop-user");
    *req.mutable_ray()->mutable_origin_world() = at::vec3(0.3, 0.1, 0.5);
    *req.mutable_ray()->mutable_direction_world() = at::vec3(0, 0, -1);
    at::Ctx ctx;
    const grpc::Status s = stub_->CreateAnchor(&ctx, req, &other);
    ASSERT_TRUE(s.ok()) << s.error_message();
    ASSERT_TRUE(app.link().wait_watched(other.anchor_id(), true, std::chrono::seconds(20)));
  };
  const RunResult r = app.run();
  ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r);
  ASSERT_FALSE(other.anchor_id().empty());
  EXPECT_TRUE(said(r, "anchor " + other.anchor_id() + " (place on 'table', by desktop-user) shown at world (0.3000, 0.1000, "))
      << all_messages(r);
  EXPECT_NE(out.str().find(other.anchor_id()), std::string::npos) << out.str();  // shown even when quiet
  EXPECT_TRUE(r.anchors.empty());  // not ours
}

// ---- the binary ----------------------------------------------------------------------------------------

TEST_F(AppTest, BinaryRunsTheCommittedTraceEndToEnd) {
  // The trace asset the README uses: mug handle, then the table spot (0.22, -0.1, 0).
  Child app(SPACEVLA_XR_BIN, {"--server", server_->address(), "--scene", "xr"},
            {{"SIM_HEADSET_TRACE", std::string(SPACEVLA_ASSETS_DIR) + "/traces/mug_handle_then_table.txt"}});
  const int status = app.wait();
  const std::string out = app.read_stdout(), err = app.read_stderr();
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << out << err;
  EXPECT_NE(out.find("grasp anchor"), std::string::npos) << out;
  EXPECT_NE(out.find("place anchor"), std::string::npos) << out;
  const auto stored = server_anchors();
  ASSERT_EQ(stored.size(), 2u);
  for (const auto& a : stored) {
    if (a.kind() == v1::GRASP) expect_grasp_on_handle(a);
    if (a.kind() == v1::PLACE) expect_place_at(a, kPlaceSpot);
  }
}

TEST_F(AppTest, NoRuntimeExitsNonZeroSayingHowToSetOne) {
  Child app(SPACEVLA_XR_BIN, {"--server", server_->address(), "--scene", "xr"},
            {{"XR_RUNTIME_JSON", dir_.file("no_such_runtime.json")}});
  const int status = app.wait();
  const std::string err = app.read_stderr();
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), kExitNoRuntime) << err;
  EXPECT_NE(err.find("no OpenXR runtime could be loaded"), std::string::npos) << err;
  EXPECT_NE(err.find("XR_RUNTIME_JSON="), std::string::npos) << err;
}

TEST_F(AppTest, MalformedTraceStopsWithTheLineNamed) {
  std::ofstream(trace_file()) << "0.0  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 1 0 0 0  0 0 1\n"
                                 "0.1  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 1 0 0 0  0 0\n";
  Child app(SPACEVLA_XR_BIN, {"--server", server_->address(), "--scene", "xr"});
  const int status = app.wait();
  const std::string err = app.read_stderr();
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), kExitNoRuntime) << err;
  EXPECT_NE(err.find(trace_file() + ":2: expected 18 values"), std::string::npos) << err;
  EXPECT_NE(err.find("xrCreateInstance failed (XR_ERROR_INITIALIZATION_FAILED)"), std::string::npos) << err;
}

TEST_F(AppTest, UnknownSceneIsRefusedWithTheReason) {
  TraceBuilder t = trace();
  t.aim(0.0, kSkyOrigin, kSkyDir);
  t.write(trace_file());
  AppOptions o = options();
  o.link.scene_id = "nope";
  std::ostringstream out, err;
  XrClientApp app(o, out, err);
  const RunResult r = app.run();
  EXPECT_EQ(r.exit_code, kExitSceneRefused);
  EXPECT_NE(err.str().find("refused scene 'nope': NOT_FOUND"), std::string::npos) << err.str();
}

}  // namespace

namespace {

// Calibration mode: the user touches three known table points; the app solves T_world_stage.
TEST_F(AppTest, ThreePointCalibrationByTouchingTablePoints) {
  // The true calibration differs from the default (the user stands turned and offset).
  Eigen::Isometry3d truth = default_T_world_stage();
  truth = Eigen::AngleAxisd(0.3, Vector3d::UnitZ()) * truth;
  truth.translation() += Vector3d(0.4, -0.9, 0.0);
  const std::vector<Vector3d> world{{0.35, -0.2, 0.0}, {0.35, 0.2, 0.0}, {0.05, 0.0, 0.0}};
  // Touch offsets: 1-2 mm of hand noise (fixed, so the test is deterministic).
  const std::vector<Vector3d> noise{{0.001, -0.002, 0.0005}, {-0.0015, 0.001, -0.001}, {0.0005, 0.0015, 0.001}};
  TraceBuilder t(truth);
  for (size_t i = 0; i < world.size(); ++i) {
    const Vector3d p = world[i] + noise[i];
    t.select_at(0.1 + 0.3 * static_cast<double>(i), p, Vector3d(0, 0, -1));
  }
  t.write(trace_file());
  AppOptions o = options();
  o.calibration_points_world = world;
  o.calibration_out = dir_.file("calibration.json");
  o.link.scene_id = "not-needed";  // calibration does not use the anchor server
  std::ostringstream out, err;
  XrClientApp app(o, out, err);
  const RunResult r = app.run();
  ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r) << err.str();
  ASSERT_TRUE(r.calibration.has_value()) << all_messages(r);
  std::printf("[ calibration ] touched 3 table points with 1-2 mm noise: RMS residual %.2f mm\n",
              r.calibration->rms_residual_m * 1e3);
  EXPECT_LT(r.calibration->rms_residual_m, 0.003);
  const Eigen::Isometry3d solved = load_T_world_stage(o.calibration_out);
  const Vector3d mug_stage = truth.inverse() * Vector3d(0.1, 0.0, 0.05);
  EXPECT_LT((solved * mug_stage - Vector3d(0.1, 0.0, 0.05)).norm(), 0.004);
  EXPECT_TRUE(said(r, "calibration solved: RMS residual")) << all_messages(r);
  EXPECT_TRUE(server_anchors().empty());
}

}  // namespace

namespace {

int message_index(const RunResult& r, const std::string& needle) {
  for (size_t i = 0; i < r.messages.size(); ++i) {
    if (r.messages[i].find(needle) != std::string::npos) return static_cast<int>(i);
  }
  return -1;
}

// The headset takes input focus away (system menu) while the user presses select, then gives it back.
TEST_F(AppTest, InputFocusLossPausesSelectionUntilFocusReturns) {
  TraceBuilder t = trace();
  t.aim(0.0, kHandleOrigin, kHandleDir);
  t.select_at(0.2, kHandleOrigin, kHandleDir);  // pressed 0.3-0.4 s: while unfocused
  t.select_at(0.6, kHandleOrigin, kHandleDir);  // pressed 0.7-0.8 s: focused again
  t.write(trace_file());
  ::setenv("SIM_HEADSET_UNFOCUSED", "0.25,0.5", 1);
  std::ostringstream out, err;
  XrClientApp app(options(), out, err);
  int unfocused_frames = 0;
  app.on_frame = [&](const FrameReport& f) { unfocused_frames += f.focused ? 0 : 1; };
  const RunResult r = app.run();
  ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r);
  EXPECT_GT(unfocused_frames, 15);  // frames went on while unfocused (0.25 s at 90 Hz ~ 22)
  const int away = message_index(r, "took input focus away"), back = message_index(r, "input focus back"),
            grasp = message_index(r, "grasp anchor ");
  ASSERT_GE(away, 0) << all_messages(r);
  ASSERT_GT(back, away) << all_messages(r);
  EXPECT_GT(grasp, back) << all_messages(r);  // the press while unfocused made nothing
  ASSERT_EQ(r.anchors.size(), 1u) << all_messages(r);
  expect_grasp_on_handle(r.anchors[0]);
  EXPECT_EQ(server_anchors().size(), 1u);
}

}  // namespace

namespace {

// The suggested bindings work on every controller the app knows: the headset emulates each profile.
TEST_F(AppTest, EveryControllerProfileSelects) {
  TraceBuilder t = trace();
  grasp_then_place(t);
  t.write(trace_file());
  for (const char* profile : {"/interaction_profiles/oculus/touch_controller", "/interaction_profiles/valve/index_controller",
                              "/interaction_profiles/htc/vive_controller", "/interaction_profiles/khr/simple_controller"}) {
    SCOPED_TRACE(profile);
    ::setenv("SIM_HEADSET_PROFILE", profile, 1);
    std::ostringstream out, err;
    XrClientApp app(options(), out, err);
    const RunResult r = app.run();
    ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r);
    EXPECT_TRUE(said(r, std::string("right hand interaction profile: ") + profile)) << all_messages(r);
    ASSERT_EQ(r.anchors.size(), 2u) << all_messages(r);
    expect_grasp_on_handle(r.anchors[0]);
    expect_place_at(r.anchors[1], kPlaceSpot);
  }
}

// --graphics headless against a runtime that needs graphics (without it, auto opens an OpenGL session:
// graphics_test.cpp).
TEST_F(AppTest, HeadlessAskedOfARuntimeWithoutHeadlessSessionsIsRefusedClearly) {
  TraceBuilder t = trace();
  t.aim(0.0, kSkyOrigin, kSkyDir);
  t.write(trace_file());
  ::setenv("SIM_HEADSET_NO_HEADLESS", "1", 1);
  AppOptions o = options();
  o.graphics = "headless";
  std::ostringstream out, err;
  XrClientApp app(o, out, err);
  const RunResult r = app.run();
  EXPECT_EQ(r.exit_code, kExitNoHeadless);
  EXPECT_NE(err.str().find("--graphics headless: the runtime offers no XR_MND_headless (it offers "
                           "XR_KHR_opengl_enable: try --graphics opengl)"),
            std::string::npos)
      << err.str();
}

}  // namespace

namespace {

// The anchor server is not up yet when the client starts: it says so, keeps going, and works once the
// server comes.
TEST_F(AppTest, StartsWithoutTheAnchorServerAndConnectsWhenItComes) {
  v1::Anchor desktop;
  {
    v1::CreateAnchorRequest req;
    req.set_scene_id("xr");
    req.set_kind(v1::PLACE);
    req.set_author("desktop-user");
    *req.mutable_ray()->mutable_origin_world() = at::vec3(0.3, 0.1, 0.5);
    *req.mutable_ray()->mutable_direction_world() = at::vec3(0, 0, -1);
    at::Ctx ctx;
    ASSERT_TRUE(stub_->CreateAnchor(&ctx, req, &desktop).ok());
  }
  const int port = server_->port();
  const std::string address = server_->address();
  server_->kill9();
  TraceBuilder t = trace();
  t.aim(0.0, kHandleOrigin, kHandleDir);
  t.select_at(0.1, kHandleOrigin, kHandleDir);  // refused: no server yet
  t.select_at(0.6, kHandleOrigin, kHandleDir);  // the server is up
  t.write(trace_file());
  std::ostringstream out, err;
  XrClientApp app(options(), out, err);
  bool started = false;
  app.on_frame = [&](const FrameReport& f) {
    if (started || f.frame < 40) return;
    started = true;
    EXPECT_FALSE(f.server_available);
    server_ = std::make_unique<AnchorServerProcess>(dir_.file("anchors.db"), port);
    ASSERT_TRUE(app.link().wait_watched(desktop.anchor_id(), true, std::chrono::seconds(20)));
  };
  const RunResult r = app.run();
  ASSERT_TRUE(started);
  ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r);
  EXPECT_TRUE(said(r, "anchor server at " + address + " unavailable")) << all_messages(r);
  EXPECT_TRUE(said(r, "select ignored: the anchor server is unavailable")) << all_messages(r);
  EXPECT_TRUE(said(r, "anchor " + desktop.anchor_id() + " (place on 'table', by desktop-user) shown")) << all_messages(r);
  ASSERT_EQ(r.anchors.size(), 1u) << all_messages(r);
  expect_grasp_on_handle(r.anchors[0]);
  connect();
  EXPECT_EQ(server_anchors().size(), 2u);
}

}  // namespace

namespace {

// --max-frames: the application asks the runtime to end the session (xrRequestExitSession) and exits
// through STOPPING / EXITING like any other end.
TEST_F(AppTest, MaxFramesEndsTheSessionThroughTheRuntime) {
  TraceBuilder t = trace();
  t.aim(0.0, kSkyOrigin, kSkyDir);
  t.aim(5.0, kSkyOrigin, kSkyDir);
  t.write(trace_file());
  AppOptions o = options();
  o.max_frames = 20;
  std::ostringstream out, err;
  XrClientApp app(o, out, err);
  const RunResult r = app.run();
  ASSERT_EQ(r.exit_code, kExitOk) << all_messages(r);
  EXPECT_GE(r.frames, 20);
  EXPECT_LE(r.frames, 22);
  EXPECT_TRUE(said(r, "session state XR_SESSION_STATE_EXITING")) << all_messages(r);
}

}  // namespace
