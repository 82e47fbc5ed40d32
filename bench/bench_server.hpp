// An anchor server on loopback for the benchmarks: an AnchorEngine over a fresh SQLite file in the
// temp directory, its gRPC server on a free port, and a client with a deadline on every call.
#pragma once

#include <filesystem>
#include <string>

#include "spacevla/loop/anchor_client.hpp"
#include "spacevla/anchor_server/service.hpp"

namespace spacevla::bench {

class LoopbackAnchorServer {
 public:
  explicit LoopbackAnchorServer(const std::string& db_name)
      : engine_(options(db_name)), server_(engine_, config()), client_("127.0.0.1:" + std::to_string(server_.port())) {}
  ~LoopbackAnchorServer() { server_.Shutdown(); }

  anchor_server::AnchorEngine& engine() { return engine_; }
  loop::AnchorClient& client() { return client_; }

 private:
  static anchor_server::EngineOptions options(const std::string& db_name) {
    const std::filesystem::path db = std::filesystem::temp_directory_path() / db_name;
    for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(db.string() + suffix);
    anchor_server::EngineOptions o;
    o.db_path = db.string();
    o.assets_dir = SPACEVLA_ASSETS_DIR;
    return o;
  }
  static anchor_server::ServerConfig config() {
    anchor_server::ServerConfig c;
    c.listen_address = "127.0.0.1:0";
    return c;
  }

  anchor_server::AnchorEngine engine_;
  anchor_server::AnchorServer server_;
  loop::AnchorClient client_;
};

}  // namespace spacevla::bench
