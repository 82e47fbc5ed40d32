// The gRPC face of the anchor server: AnchorService as a thin adapter over AnchorEngine, with
// optional bearer-token auth, optional TLS, message-size limits and the standard health service.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "spacevla/anchor_server/engine.hpp"
#include "spacevla/v1/anchor.grpc.pb.h"

namespace spacevla::anchor_server {

struct ServerConfig {
  std::string listen_address = "127.0.0.1:50051";  // port 0 picks a free port
  std::string bearer_token;      // when set, every call needs "authorization: Bearer <token>"
  std::string tls_cert_file;     // PEM; with tls_key_file enables TLS
  std::string tls_key_file;
  int max_message_bytes = 64 << 20;  // both directions; meshes are limited to 32 MiB
};

class AnchorServiceImpl final : public v1::AnchorService::Service {
 public:
  AnchorServiceImpl(AnchorEngine& engine, std::string bearer_token);

  grpc::Status CreateScene(grpc::ServerContext*, const v1::CreateSceneRequest*, v1::Scene*) override;
  grpc::Status GetScene(grpc::ServerContext*, const v1::GetSceneRequest*, v1::Scene*) override;
  grpc::Status ListScenes(grpc::ServerContext*, const v1::ListScenesRequest*, v1::ListScenesResponse*) override;
  grpc::Status DeleteScene(grpc::ServerContext*, const v1::DeleteSceneRequest*, v1::DeleteSceneResponse*) override;
  grpc::Status AddObject(grpc::ServerContext*, const v1::AddObjectRequest*, v1::Scene*) override;
  grpc::Status SetObjectPoses(grpc::ServerContext*, const v1::SetObjectPosesRequest*, v1::Scene*) override;
  grpc::Status SetStage(grpc::ServerContext*, const v1::SetStageRequest*, v1::Scene*) override;
  grpc::Status CreateAnchor(grpc::ServerContext*, const v1::CreateAnchorRequest*, v1::Anchor*) override;
  grpc::Status GetAnchor(grpc::ServerContext*, const v1::GetAnchorRequest*, v1::Anchor*) override;
  grpc::Status ListAnchors(grpc::ServerContext*, const v1::ListAnchorsRequest*, v1::ListAnchorsResponse*) override;
  grpc::Status UpdateAnchor(grpc::ServerContext*, const v1::UpdateAnchorRequest*, v1::Anchor*) override;
  grpc::Status DeleteAnchor(grpc::ServerContext*, const v1::DeleteAnchorRequest*, v1::DeleteAnchorResponse*) override;
  grpc::Status Raycast(grpc::ServerContext*, const v1::RaycastRequest*, v1::RaycastResponse*) override;
  grpc::Status RenderMasks(grpc::ServerContext*, const v1::RenderMasksRequest*, v1::RenderMasksResponse*) override;
  grpc::Status WatchAnchors(grpc::ServerContext*, const v1::WatchAnchorsRequest*,
                            grpc::ServerWriter<v1::AnchorEvent>*) override;

 private:
  // UNAUTHENTICATED unless the token matches (or none is configured); CANCELLED / DEADLINE_EXCEEDED
  // when the client already gave up.
  grpc::Status admit(grpc::ServerContext* context) const;

  AnchorEngine& engine_;
  std::string bearer_token_;
};

// A running server. Shutdown (or destruction) ends open WatchAnchors streams and waits for calls.
class AnchorServer {
 public:
  // Throws std::runtime_error when the address cannot be bound or the TLS files cannot be read.
  AnchorServer(AnchorEngine& engine, const ServerConfig& config);
  ~AnchorServer();
  int port() const { return port_; }
  void Wait() { server_->Wait(); }
  void Shutdown();

 private:
  AnchorEngine& engine_;
  std::unique_ptr<AnchorServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  bool stopped_ = false;
};

}  // namespace spacevla::anchor_server
