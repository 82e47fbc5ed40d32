// Predict over loopback gRPC (PolicyService + the grpc backend, RemotePolicy) against the same backend
// called in-process, in the same run. The measured policy is `hold` (its compute is nil), so the
// difference is what the transport costs a policy per control step: serialising the marked frame,
// two HTTP/2 hops on loopback, validation and the copy into a PolicyInput. Prints JSON.
//   bench_policy [iterations]   (default 1000 per image size)
#include <nlohmann/json.hpp>

#include <cstdlib>
#include <iostream>

#include "bench_scene.hpp"
#include "spacevla/policy/hold_policy.hpp"
#include "spacevla/policy/policy_service.hpp"
#include "spacevla/policy/remote_policy.hpp"

namespace sp = spacevla::policy;
using spacevla::bench::percentile;
using spacevla::bench::time_us;

int main(int argc, char** argv) {
  const int iterations = argc > 1 ? std::max(10, std::atoi(argv[1])) : 1000;
  sp::HoldPolicy hold;
  sp::PolicyServerConfig config;
  config.listen_address = "127.0.0.1:0";
  sp::PolicyServer server(hold, {}, config);
  sp::RemotePolicy remote({"127.0.0.1:" + std::to_string(server.port())});

  nlohmann::json rows = nlohmann::json::array();
  for (const cv::Size size : {cv::Size(224, 224), cv::Size(640, 480)}) {
    sp::PolicyInput in;
    in.rgb_marked = cv::Mat3b(size, cv::Vec3b(128, 100, 80));
    in.instruction = "Pick up the object by the green region and place it on the blue region.";
    in.robot = sp::RobotState{};
    double sink = 0;
    for (int i = 0; i < 50; ++i) sink += remote.predict(in).action[6];  // warm the channel and buffers
    const auto local = time_us(iterations, [&] { sink += hold.predict(in).action[6]; });
    const auto grpc = time_us(iterations, [&] { sink += remote.predict(in).action[6]; });
    const double local_us = percentile(local, 0.5), grpc_us = percentile(grpc, 0.5);
    rows.push_back({{"image", std::to_string(size.width) + "x" + std::to_string(size.height)},
                    {"in_process_us_p50", local_us},
                    {"grpc_loopback_us_p50", grpc_us},
                    {"grpc_loopback_us_p90", percentile(grpc, 0.9)},
                    {"grpc_overhead_us_p50", grpc_us - local_us},
                    {"ratio_grpc_over_in_process", local_us > 0 ? grpc_us / local_us : 0.0},
                    {"share_of_10hz_step_budget", (grpc_us - local_us) / 100000.0},
                    {"gripper_sum_check", sink}});
  }
  std::cout << nlohmann::json{{"bench", "bench_policy"},
                              {"policy", "hold"},
                              {"iterations", iterations},
                              {"results", rows}}
                   .dump(2)
            << std::endl;
  return 0;
}
