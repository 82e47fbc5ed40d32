// policy_server --backend tinyvla, live: the real binary loads a checkpoint, serves Predict on loopback,
// and what a gRPC client gets equals what the same checkpoint predicts in-process — including the
// temporal ensemble, which needs episode_id / step_index to cross the wire.
#include <gtest/gtest.h>

#include <filesystem>

#include "child_process.hpp"
#include "spacevla/policy/remote_policy.hpp"
#include "spacevla/tinyvla/checkpoint.hpp"
#include "spacevla/tinyvla/tinyvla_policy.hpp"
#include "tinyvla_fixtures.hpp"

namespace fs = std::filesystem;
using namespace spacevla;
using spacevla::policy::testing::ChildProcess;

namespace {

const char* kInstruction = "Pick up the object by the green region";  // the fixture's vocabulary

policy::PolicyInput frame(int step) {
  policy::PolicyInput in;
  in.rgb_marked = cv::Mat3b(60, 80, cv::Vec3b(90, 100, 110));
  in.rgb_marked(cv::Rect(16 + 5 * step, 26, 8, 8)).setTo(cv::Vec3b(0, 255, 0));
  in.instruction = kInstruction;
  in.robot = policy::RobotState{};
  in.robot->T_world_tcp.translation() = Eigen::Vector3d(0.3, 0.05 * step, 0.2);
  in.robot->gripper_opening = 1.0;
  in.episode_id = "served-episode";
  in.step_index = step;
  return in;
}

}  // namespace

TEST(TinyVlaServed, PolicyServerAnswersWhatTheCheckpointPredictsInProcess) {
  const fs::path dir = fs::temp_directory_path() / ("tinyvla_served_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  tinyvla::save_checkpoint(tinyvla::testing::small_checkpoint(21), dir.string());
  ChildProcess server(
      {POLICY_SERVER_BIN, "--backend", "tinyvla", "--checkpoint", dir.string(), "--listen", "127.0.0.1:0"});
  const int port = server.wait_for_port("policy_server listening on port ");
  ASSERT_GT(port, 0);
  policy::RemotePolicy remote({"127.0.0.1:" + std::to_string(port)});
  tinyvla::TinyVlaPolicy local(dir.string());
  double moved = 0;
  for (int step = 0; step < 4; ++step) {
    const auto in = frame(step);
    const auto r = remote.predict(in), l = local.predict(in);
    for (std::size_t d = 0; d < policy::kActionSize; ++d)
      EXPECT_NEAR(r.action[d], l.action[d], 1e-6) << "step " << step << " dimension " << d;
    ASSERT_EQ(r.chunk.size(), l.chunk.size());
    for (int d = 0; d < 3; ++d) moved += std::abs(l.action[d]);
  }
  EXPECT_GT(moved, 0.0);  // the comparison is between real predictions, not zeros
  fs::remove_all(dir);
}
