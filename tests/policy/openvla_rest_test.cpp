// The openvla-rest backend against a local HTTP server that speaks OpenVLA's deploy.py protocol
// (fake_openvla_server.py, Python standard library), and json_numpy / base64 on their own.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <memory>

#include "child_process.hpp"
#include "spacevla/policy/json_numpy.hpp"
#include "spacevla/policy/openvla_rest_policy.hpp"
#include "spacevla/policy/policy_service.hpp"
#include "spacevla/policy/remote_policy.hpp"

namespace sp = spacevla::policy;
using spacevla::policy::testing::ChildProcess;

namespace {

sp::PolicyInput uniform_input(int w, int h, cv::Vec3b rgb, const std::string& instruction, const std::string& key = "") {
  sp::PolicyInput in;
  in.rgb_marked = cv::Mat3b(h, w, rgb);
  in.instruction = instruction;
  in.unnorm_key = key;
  return in;
}

class OpenVlaRestTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    server_ = std::make_unique<ChildProcess>(std::vector<std::string>{SYSTEM_PYTHON3, FAKE_OPENVLA_SERVER, "--port", "0"});
    port_ = server_->wait_for_port("fake_openvla_server listening on port ");
  }
  static void TearDownTestSuite() { server_.reset(); }
  void SetUp() override { ASSERT_GT(port_, 0) << "the fake OpenVLA server did not start"; }

  static sp::OpenVlaRestOptions options(const std::string& path = "/act") {
    sp::OpenVlaRestOptions o;
    o.url = "http://127.0.0.1:" + std::to_string(port_) + path;
    o.timeout = std::chrono::milliseconds(20000);
    return o;
  }
  static sp::PolicyError expect_error(sp::Policy& policy, const sp::PolicyInput& in,
                                      sp::Clock::time_point deadline = sp::Clock::time_point::max()) {
    try {
      policy.predict(in, deadline);
    } catch (const sp::PolicyError& e) {
      return e;
    }
    ADD_FAILURE() << "predict succeeded";
    return sp::PolicyError(sp::PolicyErrorCode::kInternal, "");
  }

  static std::unique_ptr<ChildProcess> server_;
  static int port_;
};
std::unique_ptr<ChildProcess> OpenVlaRestTest::server_;
int OpenVlaRestTest::port_ = 0;

}  // namespace

TEST(JsonNumpy, Base64AsRfc4648) {
  EXPECT_EQ(sp::base64_encode("Man", 3), "TWFu");
  EXPECT_EQ(sp::base64_encode("Ma", 2), "TWE=");
  EXPECT_EQ(sp::base64_encode("M", 1), "TQ==");
  EXPECT_EQ(sp::base64_encode("", 0), "");
  EXPECT_EQ(sp::base64_decode("TWFu"), "Man");
  EXPECT_EQ(sp::base64_decode("TWE="), "Ma");
  EXPECT_EQ(sp::base64_decode("TQ=="), "M");
  EXPECT_THROW(sp::base64_decode("TQ="), std::invalid_argument);
  EXPECT_THROW(sp::base64_decode("T!=="), std::invalid_argument);
}

TEST(JsonNumpy, ImagesAndActions) {
  cv::Mat3b rgb(2, 3, cv::Vec3b(1, 2, 3));
  rgb(1, 2) = cv::Vec3b(250, 251, 252);
  const nlohmann::json j = sp::json_numpy_from_rgb(rgb);
  EXPECT_EQ(j["dtype"], "|u1");
  EXPECT_EQ(j["shape"], nlohmann::json::array({2, 3, 3}));
  const sp::JsonNumpyArray back = sp::json_numpy_decode(j);
  ASSERT_EQ(back.values.size(), 18u);
  EXPECT_EQ(back.values[0], 1);
  EXPECT_EQ(back.values[2], 3);
  EXPECT_EQ(back.values[17], 252) << "C order: row 1, column 2, channel B last";
  // <f8 [2]: 0.5, -1.25 (bytes as numpy writes them on a little-endian machine)
  const double two[2] = {0.5, -1.25};
  const sp::JsonNumpyArray f8 = sp::json_numpy_decode({{"__numpy__", sp::base64_encode(two, 16)}, {"dtype", "<f8"}, {"shape", {2}}});
  EXPECT_EQ(f8.values, (std::vector<double>{0.5, -1.25}));
  try {
    sp::json_numpy_decode({{"__numpy__", sp::base64_encode(two, 16)}, {"dtype", "<f8"}, {"shape", {3}}});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "\"__numpy__\": 16 bytes, expected 24 for shape [3] of <f8");
  }
  EXPECT_THROW(sp::json_numpy_decode({{"__numpy__", ""}, {"dtype", ">f8"}, {"shape", {0}}}), std::invalid_argument);
  EXPECT_THROW(sp::json_numpy_decode(nlohmann::json::array({1, 2})), std::invalid_argument);
}

TEST_F(OpenVlaRestTest, RequestBodyIsDeployPyFormat) {
  sp::OpenVlaRestPolicy policy(options());
  const nlohmann::json body = nlohmann::json::parse(policy.request_body(uniform_input(64, 48, {10, 20, 30}, "pick it up")));
  EXPECT_EQ(body["instruction"], "pick it up");
  EXPECT_FALSE(body.contains("unnorm_key")) << "deploy.py reads payload.get('unnorm_key', None)";
  EXPECT_EQ(body["image"]["dtype"], "|u1");
  EXPECT_EQ(body["image"]["shape"], nlohmann::json::array({224, 224, 3})) << "resized to OpenVLA's 224 x 224";
  EXPECT_EQ(body["image"]["__numpy__"].get<std::string>().size(), 4u * 224 * 224 * 3 / 3);
  const nlohmann::json keyed = nlohmann::json::parse(policy.request_body(uniform_input(224, 224, {0, 0, 0}, "x", "spacevla_anchors")));
  EXPECT_EQ(keyed["unnorm_key"], "spacevla_anchors");
}

TEST_F(OpenVlaRestTest, PredictsThroughTheRestServer) {
  sp::OpenVlaRestPolicy policy(options());
  // 64 x 48 is upscaled, 448 x 448 area-averaged: a uniform frame keeps its colour either way.
  for (const cv::Size size : {cv::Size(64, 48), cv::Size(448, 448), cv::Size(224, 224)}) {
    const sp::PolicyOutput out = policy.predict(uniform_input(size.width, size.height, {51, 102, 255}, "pick", "spacevla_anchors"));
    SCOPED_TRACE(size);
    EXPECT_NEAR(out.action[0], 0.002, 1e-12);
    EXPECT_NEAR(out.action[1], 0.004, 1e-12);
    EXPECT_NEAR(out.action[2], 0.01, 1e-12);
    EXPECT_NEAR(out.action[3], 0.004, 1e-12) << "0.001 x len('pick')";
    EXPECT_EQ(out.action[4], 0.0);
    EXPECT_NEAR(out.action[5], -0.002, 1e-12);
    EXPECT_EQ(out.action[6], 1.0);
    EXPECT_TRUE(out.chunk.empty());
    EXPECT_GT(out.inference_ms, 0.0);
  }
  // Without an unnorm_key the server picks its default, as deploy.py does.
  EXPECT_NEAR(policy.predict(uniform_input(224, 224, {0, 0, 0}, "ab")).action[3], 0.002, 1e-12);
}

TEST_F(OpenVlaRestTest, ChunksAndFloat32Replies) {
  sp::OpenVlaRestPolicy policy(options());
  const sp::PolicyOutput out = policy.predict(uniform_input(224, 224, {255, 0, 0}, "chunk"));
  ASSERT_EQ(out.chunk.size(), 3u);
  EXPECT_NEAR(out.action[0], 0.01, 1e-9) << "float32";
  EXPECT_EQ(out.chunk[0], out.action);
  EXPECT_EQ(out.chunk[2], out.action);
}

TEST_F(OpenVlaRestTest, ErrorRepliesBecomeClearErrors) {
  sp::OpenVlaRestPolicy policy(options());
  const sp::PolicyError e = expect_error(policy, uniform_input(224, 224, {0, 0, 0}, "pick", "bridge_orig"));
  EXPECT_EQ(e.code(), sp::PolicyErrorCode::kUnknown);
  EXPECT_NE(std::string(e.what()).find("answered \"error\""), std::string::npos) << e.what();
  EXPECT_NE(std::string(e.what()).find("'bridge_orig' was sent"), std::string::npos) << e.what();
  EXPECT_NE(std::string(e.what()).find("http://127.0.0.1:" + std::to_string(port_) + "/act"), std::string::npos) << e.what();

  const sp::PolicyError shape = expect_error(policy, uniform_input(224, 224, {0, 0, 0}, "badshape"));
  EXPECT_EQ(shape.code(), sp::PolicyErrorCode::kUnknown);
  EXPECT_NE(std::string(shape.what()).find("shape [6], expected [7]"), std::string::npos) << shape.what();

  const sp::PolicyError wild = expect_error(policy, uniform_input(224, 224, {0, 0, 0}, "wild"));
  EXPECT_EQ(wild.code(), sp::PolicyErrorCode::kInternal);
  EXPECT_NE(std::string(wild.what()).find("action[2] (dz) = 0.9 is outside [-0.5, 0.5] m"), std::string::npos) << wild.what();

  sp::OpenVlaRestPolicy wrong_path(options("/predict"));
  const sp::PolicyError http = expect_error(wrong_path, uniform_input(224, 224, {0, 0, 0}, "pick"));
  EXPECT_EQ(http.code(), sp::PolicyErrorCode::kUnknown);
  EXPECT_NE(std::string(http.what()).find("answered HTTP 404"), std::string::npos) << http.what();
}

TEST_F(OpenVlaRestTest, TimeoutsAndDeadlines) {
  sp::OpenVlaRestOptions o = options();
  o.timeout = std::chrono::milliseconds(300);
  sp::OpenVlaRestPolicy policy(o);
  const sp::PolicyError e = expect_error(policy, uniform_input(224, 224, {0, 0, 0}, "sleep"));
  EXPECT_EQ(e.code(), sp::PolicyErrorCode::kDeadlineExceeded);
  EXPECT_NE(std::string(e.what()).find("no reply within 300 ms"), std::string::npos) << e.what();
  // The caller's deadline, when earlier, bounds the request.
  sp::OpenVlaRestPolicy patient(options());
  const sp::PolicyError d = expect_error(patient, uniform_input(224, 224, {0, 0, 0}, "sleep"),
                                         sp::Clock::now() + std::chrono::milliseconds(200));
  EXPECT_EQ(d.code(), sp::PolicyErrorCode::kDeadlineExceeded) << d.what();
  // ... and the same client works again afterwards (a fresh connection).
  EXPECT_NEAR(patient.predict(uniform_input(224, 224, {0, 0, 0}, "abc")).action[3], 0.003, 1e-12);
}

TEST_F(OpenVlaRestTest, NothingListeningIsUnavailable) {
  sp::OpenVlaRestOptions o;
  o.url = "http://127.0.0.1:1/act";  // a privileged port nothing here listens on
  sp::OpenVlaRestPolicy policy(o);
  const sp::PolicyError e = expect_error(policy, uniform_input(224, 224, {0, 0, 0}, "pick"));
  EXPECT_EQ(e.code(), sp::PolicyErrorCode::kUnavailable);
  EXPECT_NE(std::string(e.what()).find("is vla-scripts/deploy.py running there?"), std::string::npos) << e.what();
  EXPECT_THROW(sp::OpenVlaRestPolicy(sp::OpenVlaRestOptions{"127.0.0.1:8000/act"}), std::invalid_argument);
}

// The whole path a user takes: PolicyService (policy_server's code) in front of the REST backend,
// called through the grpc backend.
TEST_F(OpenVlaRestTest, ServedAsPolicyService) {
  sp::OpenVlaRestPolicy rest(options());
  sp::PolicyServiceOptions service_options;
  service_options.stats = sp::DatasetStatistics::parse(
      R"({"spacevla_anchors": {"action": {"mean": [0,0,0,0,0,0,0], "std": [0,0,0,0,0,0,0], "min": [0,0,0,0,0,0,0],
          "max": [0,0,0,0,0,0,0], "q01": [0,0,0,0,0,0,0], "q99": [0,0,0,0,0,0,0]}, "num_transitions": 1, "num_trajectories": 1}})",
      "dataset_statistics.json");
  sp::PolicyServerConfig config;
  config.listen_address = "127.0.0.1:0";
  sp::PolicyServer server(rest, std::move(service_options), config);
  sp::RemotePolicy client({"127.0.0.1:" + std::to_string(server.port())});
  const sp::PolicyOutput out = client.predict(uniform_input(96, 96, {255, 255, 255}, "pick"));  // key: the only one
  EXPECT_NEAR(out.action[0], 0.01, 1e-7) << "float on the wire";
  EXPECT_NEAR(out.action[3], 0.004, 1e-7);
  EXPECT_GT(out.inference_ms, 0.0);
  try {
    client.predict(uniform_input(96, 96, {0, 0, 0}, "pick", "bridge_orig"));
    FAIL() << "an unknown unnorm_key must not reach the REST server";
  } catch (const sp::PolicyError& e) {
    EXPECT_EQ(e.code(), sp::PolicyErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("unnorm_key 'bridge_orig' is not in dataset_statistics.json (its keys: 'spacevla_anchors')"),
              std::string::npos)
        << e.what();
  }
}
