// policy_server: serves spacevla.v1.PolicyService (and grpc.health.v1.Health) over gRPC with one of the
// registered policy backends.
#include <CLI/CLI.hpp>

#include <iostream>
#include <thread>

#include "spacevla/policy/backends.hpp"
#include "spacevla/tinyvla/backend.hpp"
#include "spacevla/policy/policy_service.hpp"
#include "spacevla/wire/stop_signals.hpp"

int main(int argc, char** argv) {
  using namespace spacevla::policy;
  BackendRegistry registry = builtin_backends();
  spacevla::tinyvla::register_tinyvla_backend(registry);

  std::string backends_help;
  for (const BackendInfo& b : registry.backends())
    backends_help += "\n  " + b.name + ": " + b.summary + "\n      reads " + b.options;

  BackendOptions backend;
  PolicyServerConfig config;
  std::string backend_name;
  std::string stats_path;
  int timeout_ms = static_cast<int>(backend.timeout.count());
  int max_message_mb = config.max_message_bytes >> 20;

  CLI::App app{
      "SpaceVLA policy server: serves spacevla.v1.PolicyService (protos/spacevla/v1/policy.proto) over gRPC.\n"
      "Each Predict takes the anchor-marked RGB frame (RAW_RGB8 or PNG), optional depth and robot state, the\n"
      "instruction and an unnorm_key, and answers a 7-DoF action [dx dy dz droll dpitch dyaw gripper]\n"
      "(metres, world frame; radians; gripper 0 closed, 1 open) with the backend's inference time.\n"
      "Malformed requests are INVALID_ARGUMENT naming the field; grpc.health.v1 reports SERVING.\n"
      "Backends:" + backends_help +
      "\nExamples:\n"
      "  policy_server --backend openvla-rest --url http://gpu-box:8000/act --stats run/dataset_statistics.json\n"
      "  policy_server --backend grpc --target 127.0.0.1:50060    (e.g. examples/python/policy_server.py)\n"
      "  policy_server --backend hold --listen 127.0.0.1:0"};
  app.add_option("--backend", backend_name, "which policy answers (see Backends above)")
      ->required()
      ->check(CLI::IsMember(registry.names()));
  app.add_option("--listen", config.listen_address, "host:port to listen on (port 0 picks a free one)")->capture_default_str();
  app.add_option("--timeout-ms", timeout_ms,
                 "longest a prediction may take when the caller's deadline is later or absent (the caller's earlier "
                 "deadline wins)")
      ->capture_default_str()
      ->check(CLI::Range(1, 3600000));
  app.add_option("--max-message-mb", max_message_mb, "largest request or reply, MiB")->capture_default_str()->check(CLI::Range(1, 1024));
  app.add_option("--stats", stats_path,
                 "OpenVLA-layout dataset_statistics.json: its keys are the unnorm_keys accepted (others are "
                 "INVALID_ARGUMENT); an empty unnorm_key selects its only key. Without it the backend decides.")
      ->check(CLI::ExistingFile);
  app.add_option("--url", backend.url, "openvla-rest: the OpenVLA server's /act endpoint")->capture_default_str();
  app.add_option("--image-size", backend.image_size, "openvla-rest: frames are resized to this square size (0: as they are)")
      ->capture_default_str()
      ->check(CLI::Range(0, 4096));
  app.add_option("--target", backend.target, "grpc: host:port of the remote PolicyService");
  app.add_option("--checkpoint", backend.checkpoint, "tinyvla: the checkpoint folder (tinyvla.json + weights.pt)");
  app.add_option("--hold-gripper", backend.hold_gripper, "hold: the gripper command it sends (0 closed, 1 open)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  CLI11_PARSE(app, argc, argv);
  backend.timeout = std::chrono::milliseconds(timeout_ms);
  config.max_message_bytes = max_message_mb << 20;
  backend.max_message_bytes = config.max_message_bytes;
  if (backend_name == "grpc" && backend.target.empty()) {
    std::cerr << "policy_server: --backend grpc needs --target host:port" << std::endl;
    return 2;
  }

  const spacevla::wire::StopSignals stop_signals;  // before any thread starts
  try {
    PolicyServiceOptions options;
    options.default_timeout = backend.timeout;
    if (!stats_path.empty()) options.stats = DatasetStatistics::load(stats_path);
    std::unique_ptr<Policy> policy = registry.make(backend_name, backend);
    PolicyServer server(*policy, std::move(options), config);
    std::cout << "policy_server listening on port " << server.port() << " (backend " << backend_name
              << (stats_path.empty() ? "" : ", stats " + stats_path) << ")" << std::endl;
    std::thread stopper([&] {
      const int sig = stop_signals.wait();
      std::cout << "policy_server: signal " << sig << ", shutting down" << std::endl;
      server.Shutdown();
    });
    server.Wait();
    stopper.join();
  } catch (const std::exception& e) {
    std::cerr << "policy_server: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
