// examples/python/policy_server.py, live: reached through the grpc backend in-process and through the
// real policy_server binary (--backend grpc) in front of it.
#include <gtest/gtest.h>

#include <memory>

#include "child_process.hpp"
#include "health.grpc.pb.h"
#include "spacevla/policy/remote_policy.hpp"

namespace sp = spacevla::policy;
using spacevla::policy::testing::ChildProcess;

namespace {

sp::PolicyInput input_with_mark(bool green_mark, Eigen::Vector3d p_world_tcp) {
  sp::PolicyInput in;
  in.rgb_marked = cv::Mat3b(48, 64, cv::Vec3b(128, 128, 128));
  // A blue place mark always; the green grasp mark only when asked (R and B must not be swapped).
  in.rgb_marked(cv::Rect(40, 30, 6, 6)).setTo(cv::Vec3b(64, 64, 191));
  if (green_mark) in.rgb_marked(cv::Rect(10, 10, 4, 3)).setTo(cv::Vec3b(64, 191, 64));
  in.instruction = "Pick up the object by the green region and place it on the blue region.";
  in.robot = sp::RobotState{};
  in.robot->T_world_tcp.translation() = p_world_tcp;
  return in;
}

class PythonExampleTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    example_ = std::make_unique<ChildProcess>(
        std::vector<std::string>{SYSTEM_PYTHON3, PYTHON_POLICY_EXAMPLE, "--listen", "127.0.0.1:0", "--goal", "0.3,0.0,0.2"},
        std::vector<std::string>{"SPACEVLA_PY_STUBS=" PY_STUBS});
    port_ = example_->wait_for_port("policy_server.py listening on port ");
  }
  static void TearDownTestSuite() { example_.reset(); }
  void SetUp() override { ASSERT_GT(port_, 0) << "examples/python/policy_server.py did not start"; }
  static std::string address() { return "127.0.0.1:" + std::to_string(port_); }

  static std::unique_ptr<ChildProcess> example_;
  static int port_;
};
std::unique_ptr<ChildProcess> PythonExampleTest::example_;
int PythonExampleTest::port_ = 0;

void expect_servo(const sp::PolicyOutput& out) {
  // From (0.28, 0.1, 0.2) toward (0.3, 0, 0.2), at most 0.05 m per component.
  EXPECT_NEAR(out.action[0], 0.02, 1e-6);
  EXPECT_NEAR(out.action[1], -0.05, 1e-6);
  EXPECT_NEAR(out.action[2], 0.0, 1e-6);
  EXPECT_EQ(out.action[6], 1.0);
}

}  // namespace

TEST_F(PythonExampleTest, ServoesWhileTheGraspMarkIsInView) {
  sp::RemotePolicy remote({address()});
  const sp::PolicyOutput out = remote.predict(input_with_mark(true, {0.28, 0.1, 0.2}));
  expect_servo(out);
  EXPECT_GE(out.inference_ms, 0.0);
  const sp::PolicyOutput hold = remote.predict(input_with_mark(false, {0.28, 0.1, 0.2}));
  EXPECT_EQ(hold.action, (sp::Action{0, 0, 0, 0, 0, 0, 1})) << "a blue mark alone is no grasp mark";
}

TEST_F(PythonExampleTest, ErrorsPassThroughNamingTheField) {
  sp::RemotePolicy remote({address()});
  sp::PolicyInput in = input_with_mark(true, {0, 0, 0});
  in.robot.reset();
  try {
    remote.predict(in);
    FAIL();
  } catch (const sp::PolicyError& e) {
    EXPECT_EQ(e.code(), sp::PolicyErrorCode::kFailedPrecondition);
    EXPECT_NE(std::string(e.what()).find("robot: this model needs the robot state"), std::string::npos) << e.what();
  }
}

TEST_F(PythonExampleTest, BehindPolicyServer) {
  ChildProcess server({POLICY_SERVER_BIN, "--backend", "grpc", "--target", address(), "--listen", "127.0.0.1:0"});
  const int port = server.wait_for_port("policy_server listening on port ");
  ASSERT_GT(port, 0);
  const std::string front = "127.0.0.1:" + std::to_string(port);
  sp::RemotePolicy remote({front});
  expect_servo(remote.predict(input_with_mark(true, {0.28, 0.1, 0.2})));

  sp::PolicyInput empty = input_with_mark(true, {0, 0, 0});
  empty.instruction = "";
  try {
    remote.predict(empty);
    FAIL();
  } catch (const sp::PolicyError& e) {
    EXPECT_EQ(e.code(), sp::PolicyErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find(front + ": instruction: empty"), std::string::npos) << "policy_server's own check: " << e.what();
  }
  auto channel = grpc::CreateChannel(front, grpc::InsecureChannelCredentials());
  auto health = grpc::health::v1::Health::NewStub(channel);
  grpc::health::v1::HealthCheckRequest req;
  req.set_service("spacevla.v1.PolicyService");
  grpc::health::v1::HealthCheckResponse resp;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  ASSERT_TRUE(health->Check(&ctx, req, &resp).ok());
  EXPECT_EQ(resp.status(), grpc::health::v1::HealthCheckResponse::SERVING);
}
