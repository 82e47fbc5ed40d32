// PolicyService on loopback gRPC: validation naming the field, unnorm_key checks, health, message
// limits, deadlines handed to the policy, policy errors as status codes, the grpc backend, the registry.
#include <gtest/gtest.h>

#include <atomic>

#include "health.grpc.pb.h"
#include "spacevla/policy/backends.hpp"
#include "spacevla/policy/hold_policy.hpp"
#include "spacevla/policy/policy_service.hpp"
#include "spacevla/policy/remote_policy.hpp"
#include "spacevla/projection/image_io.hpp"

namespace sp = spacevla::policy;
namespace v1 = spacevla::v1;

namespace {

// A policy the tests steer: it records the deadline it was given and answers what it is told to.
class ScriptedPolicy final : public sp::Policy {
 public:
  sp::PolicyOutput predict(const sp::PolicyInput& in, sp::Clock::time_point deadline) override {
    remaining = deadline - sp::Clock::now();
    last_input = in;
    if (error) throw *error;
    sp::PolicyOutput out;
    out.action = action;
    out.chunk = chunk;
    out.inference_ms = 1.5;
    return out;
  }
  std::string name() const override { return "scripted"; }
  std::vector<std::string> unnorm_keys() const override { return keys; }

  sp::Action action{0.01, -0.02, 0.03, 0, 0, 0.1, 0};
  sp::ActionChunk chunk;
  std::optional<sp::PolicyError> error;
  std::vector<std::string> keys;
  sp::Clock::duration remaining{};
  sp::PolicyInput last_input;
};

v1::PredictRequest good_request(int w = 32, int h = 24) {
  v1::PredictRequest r;
  r.mutable_image()->set_width(w);
  r.mutable_image()->set_height(h);
  r.mutable_image()->set_encoding(v1::Image::RAW_RGB8);
  r.mutable_image()->set_data(std::string(static_cast<size_t>(w) * h * 3, '\x40'));
  r.set_instruction("Pick up the object by the green region and place it on the blue region.");
  return r;
}

struct Served {
  explicit Served(sp::Policy& policy, sp::PolicyServiceOptions options = {}, int max_message_bytes = 64 << 20) {
    sp::PolicyServerConfig config;
    config.listen_address = "127.0.0.1:0";
    config.max_message_bytes = max_message_bytes;
    server = std::make_unique<sp::PolicyServer>(policy, std::move(options), config);
    grpc::ChannelArguments args;
    args.SetMaxSendMessageSize(256 << 20);
    channel = grpc::CreateCustomChannel(address(), grpc::InsecureChannelCredentials(), args);
    stub = v1::PolicyService::NewStub(channel);
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(server->port()); }
  grpc::Status predict(const v1::PredictRequest& req, v1::PredictResponse* resp, std::chrono::milliseconds timeout = std::chrono::seconds(20)) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + timeout);
    return stub->Predict(&ctx, req, resp);
  }
  std::unique_ptr<sp::PolicyServer> server;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::PolicyService::Stub> stub;
};

void expect_invalid(Served& s, const v1::PredictRequest& req, const std::string& message) {
  v1::PredictResponse resp;
  const grpc::Status status = s.predict(req, &resp);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_EQ(status.error_message(), message);
}

const char* kOneKeyStats = R"({"spacevla_anchors": {"action": {"mean": [0,0,0,0,0,0,0], "std": [0,0,0,0,0,0,0],
    "min": [0,0,0,0,0,0,0], "max": [0,0,0,0,0,0,0], "q01": [0,0,0,0,0,0,0], "q99": [0,0,0,0,0,0,0]},
    "num_transitions": 1, "num_trajectories": 1}})";

}  // namespace

TEST(PolicyService, PredictCarriesInputAndAction) {
  ScriptedPolicy policy;
  policy.chunk = {policy.action, {0, 0, 0, 0, 0, 0, 1}};
  Served s(policy);
  v1::PredictRequest req = good_request();
  req.mutable_image()->mutable_data()->at(3 * (24 * 32 - 1)) = '\x7f';  // last pixel's R
  req.set_stage(v1::POST_GRASP);
  req.set_unnorm_key("whatever");
  v1::RobotState* robot = req.mutable_robot();
  robot->mutable_t_world_tcp()->mutable_translation()->set_x(0.3);
  robot->mutable_t_world_tcp()->mutable_translation()->set_z(0.25);
  robot->set_gripper_opening(0.4);
  v1::Image* depth = req.mutable_depth();
  depth->set_width(32);
  depth->set_height(24);
  depth->set_encoding(v1::Image::RAW_DEPTH32F);
  std::vector<float> d(32 * 24, 0.75f);
  d[5] = std::numeric_limits<float>::infinity();
  depth->set_data(reinterpret_cast<const char*>(d.data()), d.size() * 4);
  v1::PredictResponse resp;
  const grpc::Status status = s.predict(req, &resp);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(resp.action().values_size(), 7);
  EXPECT_FLOAT_EQ(resp.action().values(1), -0.02f);
  EXPECT_FLOAT_EQ(resp.action().values(5), 0.1f);
  ASSERT_EQ(resp.chunk_size(), 2);
  EXPECT_FLOAT_EQ(resp.chunk(1).values(6), 1.0f);
  EXPECT_DOUBLE_EQ(resp.inference_ms(), 1.5);
  const sp::PolicyInput& in = policy.last_input;
  EXPECT_EQ(in.rgb_marked.size(), cv::Size(32, 24));
  EXPECT_EQ(in.rgb_marked(23, 31), cv::Vec3b(0x7f, 0x40, 0x40)) << "RGB order, row-major, top-left origin";
  EXPECT_EQ(in.stage, sp::TaskStage::kPostGrasp);
  EXPECT_EQ(in.unnorm_key, "whatever") << "no statistics, no keys: passed on as sent";
  ASSERT_TRUE(in.robot.has_value());
  EXPECT_NEAR(in.robot->T_world_tcp.translation().x(), 0.3, 1e-15);
  EXPECT_NEAR(in.robot->T_world_tcp.translation().z(), 0.25, 1e-15);
  EXPECT_DOUBLE_EQ(in.robot->gripper_opening, 0.4);
  ASSERT_EQ(in.depth_m.size(), cv::Size(32, 24));
  EXPECT_FLOAT_EQ(in.depth_m(0, 0), 0.75f);
  EXPECT_TRUE(std::isinf(in.depth_m(0, 5)));
}

TEST(PolicyService, PngImages) {
  ScriptedPolicy policy;
  Served s(policy);
  cv::Mat3b rgb(24, 32, cv::Vec3b(10, 200, 30));
  v1::PredictRequest req = good_request();
  req.mutable_image()->set_encoding(v1::Image::PNG);
  req.mutable_image()->set_data(spacevla::projection::encode_png_rgb(rgb));
  v1::PredictResponse resp;
  ASSERT_TRUE(s.predict(req, &resp).ok());
  EXPECT_EQ(policy.last_input.rgb_marked(5, 5), cv::Vec3b(10, 200, 30));
  req.mutable_image()->set_width(33);
  expect_invalid(s, req, "image.data: the PNG is 32 x 24, but image.width x image.height say 33 x 24");
  req.mutable_image()->set_width(32);
  req.mutable_image()->set_data("not a png at all");
  v1::PredictResponse r2;
  const grpc::Status bad = s.predict(req, &r2);
  EXPECT_EQ(bad.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(bad.error_message().rfind("image.data: not a PNG", 0), 0u) << bad.error_message();
}

TEST(PolicyService, MalformedRequestsNameTheField) {
  ScriptedPolicy policy;
  Served s(policy);
  v1::PredictRequest r = good_request();
  r.clear_image();
  expect_invalid(s, r, "image: missing (the marked RGB frame the policy sees)");
  r = good_request();
  r.mutable_image()->mutable_data()->resize(100);
  expect_invalid(s, r, "image.data: 100 bytes, expected 32 x 24 x 3 = 2304 for RAW_RGB8");
  r = good_request();
  r.mutable_image()->set_encoding(v1::Image::RAW_GRAY8);
  expect_invalid(s, r, "image.encoding: RAW_GRAY8 is not an RGB encoding (RAW_RGB8 or PNG)");
  r = good_request();
  r.mutable_image()->set_encoding(static_cast<v1::Image::Encoding>(42));
  expect_invalid(s, r, "image.encoding: 42 is not an RGB encoding (RAW_RGB8 or PNG)");
  r = good_request();
  r.mutable_image()->set_width(0);
  expect_invalid(s, r, "image: size 0 x 24 is empty");
  r = good_request();
  r.mutable_image()->set_width(4096);
  r.mutable_image()->set_height(4096);
  expect_invalid(s, r, "image: size 4096 x 4096 is 16777216 pixels, over the limit of 4194304");
  r = good_request();
  r.set_instruction("");
  expect_invalid(s, r,
                 "instruction: empty (say what to do, e.g. \"Pick up the object by the green region and place it on the blue region.\")");
  r.set_instruction(" \t\n");
  expect_invalid(s, r,
                 "instruction: empty (say what to do, e.g. \"Pick up the object by the green region and place it on the blue region.\")");
  r = good_request();
  r.set_instruction(std::string(5000, 'a'));
  expect_invalid(s, r, "instruction: 5000 bytes, over the limit of 4096");
  r = good_request();
  r.mutable_depth()->set_encoding(v1::Image::RAW_DEPTH32F);
  r.mutable_depth()->set_width(16);
  r.mutable_depth()->set_height(24);
  expect_invalid(s, r, "depth: size 16 x 24 differs from the image's 32 x 24");
  r = good_request();
  r.mutable_depth()->set_encoding(v1::Image::RAW_DEPTH32F);
  r.mutable_depth()->set_width(32);
  r.mutable_depth()->set_height(24);
  std::vector<float> d(32 * 24, 1.0f);
  d[33] = -1.0f;
  r.mutable_depth()->set_data(reinterpret_cast<const char*>(d.data()), d.size() * 4);
  expect_invalid(s, r, "depth.data: pixel 33 (row 1, column 1) = -1.000000 is not a depth (>= 0 m or +inf)");
  r = good_request();
  r.mutable_robot()->mutable_t_world_tcp()->mutable_rotation()->set_qw(0.5);
  {
    v1::PredictResponse resp;
    const grpc::Status st = s.predict(r, &resp);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(st.error_message().rfind("robot.T_world_tcp.rotation: ", 0), 0u) << st.error_message();
  }
  r = good_request();
  r.mutable_robot();  // present but without a pose
  expect_invalid(s, r, "robot.T_world_tcp: missing");
  r = good_request();
  r.set_stage(static_cast<v1::TaskStage>(9));
  expect_invalid(s, r, "stage: 9 is not a TaskStage (PRE_GRASP or POST_GRASP)");
}

TEST(PolicyService, UnnormKeyCheckedAgainstTheStatistics) {
  ScriptedPolicy policy;
  sp::PolicyServiceOptions options;
  options.stats = sp::DatasetStatistics::parse(kOneKeyStats, "run/dataset_statistics.json");
  Served s(policy, std::move(options));
  v1::PredictRequest r = good_request();
  r.set_unnorm_key("bridge_orig");
  expect_invalid(s, r, "unnorm_key 'bridge_orig' is not in run/dataset_statistics.json (its keys: 'spacevla_anchors')");
  r.set_unnorm_key("");
  v1::PredictResponse resp;
  ASSERT_TRUE(s.predict(r, &resp).ok());
  EXPECT_EQ(policy.last_input.unnorm_key, "spacevla_anchors") << "an empty key resolves to the only one";

  ScriptedPolicy keyed;
  keyed.keys = {"a", "b"};
  Served k(keyed);
  r.set_unnorm_key("c");
  expect_invalid(k, r, "unnorm_key 'c' is not one of policy scripted's keys ('a', 'b')");
  r.set_unnorm_key("b");
  EXPECT_TRUE(k.predict(r, &resp).ok());
}

TEST(PolicyService, PolicyErrorsBecomeStatusCodes) {
  ScriptedPolicy policy;
  Served s(policy);
  v1::PredictResponse resp;
  policy.action = {0, 0, 0.7, 0, 0, 0, 1};
  grpc::Status st = s.predict(good_request(), &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INTERNAL);
  EXPECT_EQ(st.error_message(), "policy scripted: predicted action: action[2] (dz) = 0.7 is outside [-0.5, 0.5] m");
  policy.action = {0, 0, 0, 0, 0, 0, 1};
  policy.error = sp::PolicyError(sp::PolicyErrorCode::kUnavailable, "upstream down");
  st = s.predict(good_request(), &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(st.error_message(), "upstream down");
}

TEST(PolicyService, CallerDeadlineReachesThePolicy) {
  ScriptedPolicy policy;
  sp::PolicyServiceOptions options;
  options.default_timeout = std::chrono::minutes(10);
  Served s(policy, std::move(options));
  v1::PredictResponse resp;
  ASSERT_TRUE(s.predict(good_request(), &resp, std::chrono::seconds(5)).ok());
  // gRPC hands the server the caller's deadline through a monotonic-to-wall-clock conversion that can
  // be milliseconds off (5.0099 s was seen): assert "about the caller's 5 s", not the 10 min default.
  EXPECT_LT(policy.remaining, std::chrono::seconds(6)) << "the caller's 5 s, not the 10 min default";
  EXPECT_GT(policy.remaining, sp::Clock::duration::zero());
  grpc::ClientContext ctx;  // no deadline: the server's default bounds the policy
  ASSERT_TRUE(s.stub->Predict(&ctx, good_request(), &resp).ok());
  EXPECT_GT(policy.remaining, std::chrono::minutes(5));
  EXPECT_LE(policy.remaining, std::chrono::minutes(10));
}

TEST(PolicyService, MessageLimitAndHealth) {
  sp::HoldPolicy hold;
  Served s(hold, {}, 1 << 20);
  v1::PredictResponse resp;
  const grpc::Status big = s.predict(good_request(1024, 1024), &resp);  // 3 MiB
  EXPECT_EQ(big.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << big.error_message();
  ASSERT_TRUE(s.predict(good_request(), &resp).ok());
  EXPECT_FLOAT_EQ(resp.action().values(6), 1.0f);

  auto health = grpc::health::v1::Health::NewStub(s.channel);
  grpc::health::v1::HealthCheckRequest hreq;
  hreq.set_service("spacevla.v1.PolicyService");
  grpc::health::v1::HealthCheckResponse hresp;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  ASSERT_TRUE(health->Check(&ctx, hreq, &hresp).ok());
  EXPECT_EQ(hresp.status(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST(RemotePolicy, SameInterfaceOverGrpc) {
  ScriptedPolicy policy;
  Served s(policy);
  sp::RemotePolicy remote({s.address()});
  sp::PolicyInput in;
  in.rgb_marked = cv::Mat3b(24, 32, cv::Vec3b(1, 2, 3));
  in.instruction = "pick";
  in.stage = sp::TaskStage::kPostGrasp;
  in.robot = sp::RobotState{};
  in.robot->T_world_tcp.translation() = Eigen::Vector3d(0.1, 0.2, 0.3);
  in.robot->gripper_opening = 0.25;
  const sp::PolicyOutput out = remote.predict(in);
  EXPECT_NEAR(out.action[2], 0.03, 1e-7);
  EXPECT_DOUBLE_EQ(out.inference_ms, 1.5);
  EXPECT_EQ(policy.last_input.rgb_marked(0, 0), cv::Vec3b(1, 2, 3));
  EXPECT_EQ(policy.last_input.stage, sp::TaskStage::kPostGrasp);
  EXPECT_NEAR(policy.last_input.robot->T_world_tcp.translation().y(), 0.2, 1e-15);

  in.instruction = "";
  try {
    remote.predict(in);
    FAIL();
  } catch (const sp::PolicyError& e) {
    EXPECT_EQ(e.code(), sp::PolicyErrorCode::kInvalidArgument);
    EXPECT_EQ(std::string(e.what()).rfind("grpc: remote policy at " + s.address() + ": instruction: empty", 0), 0u) << e.what();
  }
  sp::RemotePolicy nowhere({"127.0.0.1:1", std::chrono::milliseconds(2000)});
  in.instruction = "pick";
  try {
    nowhere.predict(in);
    FAIL();
  } catch (const sp::PolicyError& e) {
    EXPECT_TRUE(e.code() == sp::PolicyErrorCode::kUnavailable || e.code() == sp::PolicyErrorCode::kDeadlineExceeded) << e.what();
  }
}

TEST(BackendRegistry, ListsWhatExistsAndPlugsInMore) {
  sp::BackendRegistry r = sp::builtin_backends();
  EXPECT_EQ(r.names(), (std::vector<std::string>{"openvla-rest", "grpc", "hold"}));
  try {
    r.make("tinyvla", {});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "backend 'tinyvla' does not exist (backends: openvla-rest, grpc, hold)");
  }
  r.add({"scripted", "a test backend", "", [](const sp::BackendOptions&) { return std::make_unique<ScriptedPolicy>(); }});
  EXPECT_EQ(r.make("scripted", {})->name(), "scripted");
  EXPECT_THROW(r.add({"hold", "again", "", [](const sp::BackendOptions&) { return std::make_unique<sp::HoldPolicy>(); }}),
               std::invalid_argument);
  sp::BackendOptions o;
  o.hold_gripper = 0.0;
  EXPECT_EQ(r.make("hold", o)->predict(sp::PolicyInput{}).action[6], 0.0);
  EXPECT_THROW(r.make("grpc", {}), std::invalid_argument) << "grpc needs a target";
}
