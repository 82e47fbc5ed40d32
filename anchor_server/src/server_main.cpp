// anchor_server: serves spacevla.v1.AnchorService (and grpc.health.v1.Health) over gRPC.
#include <CLI/CLI.hpp>

#include <cstdlib>
#include <iostream>
#include <thread>

#include "spacevla/anchor_server/service.hpp"
#include "spacevla/wire/stop_signals.hpp"

int main(int argc, char** argv) {
  using namespace spacevla::anchor_server;
  EngineOptions engine_options;
  engine_options.assets_dir = SPACEVLA_ASSETS_DIR;
  ServerConfig config;
  int max_message_mb = config.max_message_bytes >> 20;

  CLI::App app{"SpaceVLA anchor server: stores grasp/place anchors (SQLite) and renders per-step,\n"
               "occlusion-aware anchor masks for any camera over gRPC (spacevla.v1.AnchorService)."};
  app.add_option("--listen", config.listen_address, "host:port to listen on (port 0 picks a free one)")
      ->capture_default_str();
  app.add_option("--db", engine_options.db_path, "SQLite file holding scenes and anchors (created when absent)")
      ->capture_default_str();
  app.add_option("--assets", engine_options.assets_dir, "asset folder holding meshes/<name>.obj")->capture_default_str();
  app.add_option("--token", config.bearer_token,
                 "require 'authorization: Bearer <token>' metadata on every call (default: $SPACEVLA_TOKEN)")
      ->envname("SPACEVLA_TOKEN");
  app.add_option("--tls-cert", config.tls_cert_file, "PEM certificate: serve TLS (needs --tls-key)");
  app.add_option("--tls-key", config.tls_key_file, "PEM private key for --tls-cert");
  app.add_option("--max-message-mb", max_message_mb, "largest request or reply, MiB")->capture_default_str()
      ->check(CLI::Range(1, 1024));
  CLI11_PARSE(app, argc, argv);
  config.max_message_bytes = max_message_mb << 20;

  const spacevla::wire::StopSignals stop_signals;  // before any thread starts

  try {
    AnchorEngine engine(engine_options);
    AnchorServer server(engine, config);
    std::cout << "anchor_server listening on port " << server.port() << " (db " << engine_options.db_path
              << (config.bearer_token.empty() ? "" : ", token auth") << (config.tls_cert_file.empty() ? "" : ", TLS")
              << ")" << std::endl;
    std::thread stopper([&] {
      const int sig = stop_signals.wait();
      std::cout << "anchor_server: signal " << sig << ", shutting down" << std::endl;
      server.Shutdown();
    });
    server.Wait();
    stopper.join();
  } catch (const std::exception& e) {
    std::cerr << "anchor_server: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
