// SimService over a real gRPC server on loopback: a remote client drives an episode.
#include "spacevla/sim_backend/sim_service.hpp"

#include <gtest/gtest.h>

#include <cstring>

namespace spacevla::sim_backend {
namespace {

class SimServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    SimOptions options;
    options.assets_dir = SPACEVLA_ASSETS_DIR;
    sim_ = std::make_unique<Simulator>(options);
    service_ = std::make_unique<SimServiceImpl>(*sim_);
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    ASSERT_GT(port, 0);
    stub_ = v1::SimService::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port),
                                                        grpc::InsecureChannelCredentials()));
  }
  void TearDown() override { server_->Shutdown(); }

  grpc::Status reset(const v1::ResetRequest& req, v1::Observation* obs) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    return stub_->Reset(&ctx, req, obs);
  }
  grpc::Status step(const std::vector<float>& action, v1::Observation* obs) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::StepRequest req;
    for (float a : action) req.mutable_action()->add_values(a);
    return stub_->Step(&ctx, req, obs);
  }

  std::unique_ptr<Simulator> sim_;
  std::unique_ptr<SimServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::SimService::Stub> stub_;
};

TEST_F(SimServiceTest, ARemoteClientDrivesAnEpisode) {
  v1::Observation obs;
  {
    grpc::ClientContext ctx;
    const grpc::Status s = stub_->GetObservation(&ctx, {}, &obs);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << s.error_message();
  }
  EXPECT_EQ(step({0, 0, 0, 0, 0, 0, 1}, &obs).error_code(), grpc::StatusCode::FAILED_PRECONDITION);

  v1::ResetRequest req;
  req.set_seed(5);
  req.set_object("mug");
  req.set_want_depth(true);
  req.set_want_segmentation(true);
  req.set_camera_motion(v1::ORBIT);
  ASSERT_TRUE(reset(req, &obs).ok());
  EXPECT_EQ(obs.rgb().encoding(), v1::Image::RAW_RGB8);
  EXPECT_EQ(obs.rgb().data().size(), 224u * 224u * 3u);
  EXPECT_EQ(obs.depth().encoding(), v1::Image::RAW_DEPTH32F);
  EXPECT_EQ(obs.depth().data().size(), 224u * 224u * 4u);
  ASSERT_EQ(obs.segmentation().data().size(), 224u * 224u);
  int object_pixels = 0, table_pixels = 0;
  for (char c : obs.segmentation().data()) {
    object_pixels += c == 1;
    table_pixels += c == 2;
  }
  EXPECT_GT(object_pixels, 50);
  EXPECT_GT(table_pixels, 1000);
  EXPECT_EQ(obs.camera().intrinsics().width(), 224u);
  EXPECT_GT(obs.camera().intrinsics().fx(), 0);
  EXPECT_EQ(obs.episode().object(), "mug");
  EXPECT_EQ(obs.episode().seed(), 5u);
  EXPECT_TRUE(obs.episode().grasp_affordance() == "handle" || obs.episode().grasp_affordance() == "rim");
  ASSERT_EQ(obs.objects_size(), 1);
  EXPECT_EQ(obs.robot().joint_positions_rad_size(), 6);
  EXPECT_EQ(obs.step_index(), 0u);

  const double z0 = obs.robot().t_world_tcp().translation().z();
  const double cam_x0 = obs.camera().t_world_cam().translation().x();
  for (int i = 0; i < 4; ++i) {
    const grpc::Status st = step({0, 0, 0.01f, 0, 0, 0, 1}, &obs);
    ASSERT_TRUE(st.ok()) << st.error_code() << " " << st.error_message();
  }
  EXPECT_NEAR(obs.robot().t_world_tcp().translation().z() - z0, 0.04, 0.005);
  EXPECT_EQ(obs.step_index(), 4u);
  EXPECT_NEAR(obs.time_s(), 0.4, 1e-6);
  EXPECT_NE(obs.camera().t_world_cam().translation().x(), cam_x0);  // the orbit moved on
  EXPECT_FALSE(obs.events().done());

  // Bad actions: INVALID_ARGUMENT naming the field; the episode goes on.
  grpc::Status s = step({0, 0, 0, 0, 0, 0}, &obs);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("action.values"), std::string::npos) << s.error_message();
  s = step({0, 0, std::numeric_limits<float>::quiet_NaN(), 0, 0, 0, 1}, &obs);
  EXPECT_NE(s.error_message().find("action.values: action[2]"), std::string::npos) << s.error_message();
  ASSERT_TRUE(step({0, 0, 0, 0, 0, 0, 1}, &obs).ok());
  EXPECT_EQ(obs.step_index(), 5u);
}

TEST_F(SimServiceTest, BadResetsNameTheField) {
  v1::Observation obs;
  v1::ResetRequest req;
  req.set_object("teapot");
  grpc::Status s = reset(req, &obs);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("object"), std::string::npos) << s.error_message();
  req.set_object("pot");
  req.set_grasp_affordance("lid");
  s = reset(req, &obs);
  EXPECT_NE(s.error_message().find("affordance"), std::string::npos) << s.error_message();
  req.clear_grasp_affordance();
  req.set_camera_motion(static_cast<v1::CameraMotion>(42));
  s = reset(req, &obs);
  EXPECT_NE(s.error_message().find("camera_motion"), std::string::npos) << s.error_message();
  req.set_camera_motion(v1::SCRIPTED);
  s = reset(req, &obs);
  EXPECT_NE(s.error_message().find("camera_path: scripted camera motion needs at least one point"), std::string::npos)
      << s.error_message();
  v1::CameraPathPoint* p = req.add_camera_path();
  p->mutable_eye_world()->set_x(1.0);
  p->mutable_target_world()->set_x(1.0);
  s = reset(req, &obs);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("camera_path[0]: eye_world and target_world"), std::string::npos) << s.error_message();
  // A path the server can use: the camera sits where the client said.
  p->mutable_eye_world()->set_z(0.6);
  s = reset(req, &obs);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_NEAR(obs.camera().t_world_cam().translation().z(), 0.6, 1e-9);
}

TEST_F(SimServiceTest, ObservationsTheServerCannotSendAreRefusedAtReset) {
  v1::ResetRequest ok;
  ok.set_seed(1);
  v1::Observation before;
  ASSERT_TRUE(reset(ok, &before).ok());
  v1::ResetRequest req;
  req.set_seed(2);
  req.set_image_width(4096);
  req.set_image_height(4096);
  req.set_want_depth(true);
  req.set_want_segmentation(true);
  v1::Observation obs;
  grpc::Status s = reset(req, &obs);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("over this server's message limit of 64 MiB"), std::string::npos) << s.error_message();
  req.set_image_height(4294967295u);
  s = reset(req, &obs);
  EXPECT_NE(s.error_message().find("4096x4294967295 is outside [16, 4096]"), std::string::npos) << s.error_message();
  // The episode that was running is untouched.
  grpc::ClientContext ctx;
  ASSERT_TRUE(stub_->GetObservation(&ctx, {}, &obs).ok());
  EXPECT_EQ(obs.episode().seed(), 1u);
}

TEST_F(SimServiceTest, NonPhysicalActionsAreRejectedNamingTheComponent) {
  v1::ResetRequest req;
  req.set_seed(3);
  v1::Observation obs;
  ASSERT_TRUE(reset(req, &obs).ok());
  struct Case {
    std::vector<float> action;
    std::string needle;
  };
  for (const Case& c : {Case{{0, 0, 0, 0, 0, 0, 2.0f}, "action[6] (gripper) = 2 is outside [0, 1]"},
                        Case{{0, 0, 0, 0, 0, 0, -1.0f}, "action[6] (gripper) = -1 is outside [0, 1]"},
                        Case{{1e30f, 0, 0, 0, 0, 0, 1}, "action[0] (dx) = 1e+30 is outside [-0.5, 0.5] m"},
                        Case{{0, 0, 0, 0, 0, -4.0f, 1}, "action[5] (dyaw) = -4 is outside [-3.14159, 3.14159] rad"}}) {
    SCOPED_TRACE(c.needle);
    v1::Observation after;
    const grpc::Status s = step(c.action, &after);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find(c.needle), std::string::npos) << s.error_message();
  }
  // Nothing advanced; an action within the envelope but past the per-step limits is clamped.
  v1::Observation after;
  ASSERT_TRUE(step({0.3f, 0, 0, 0, 0, 0, 1}, &after).ok());
  EXPECT_EQ(after.step_index(), 1u);
  EXPECT_LT(after.robot().t_world_tcp().translation().x() - obs.robot().t_world_tcp().translation().x(), 0.06);
}

}  // namespace
}  // namespace spacevla::sim_backend
