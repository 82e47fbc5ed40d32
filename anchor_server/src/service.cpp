#include "spacevla/anchor_server/service.hpp"

#include <grpcpp/health_check_service_interface.h>

#include "spacevla/wire/convert.hpp"

#include <algorithm>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace spacevla::anchor_server {

using grpc::ServerContext;
using grpc::Status;
using grpc::StatusCode;

AnchorServiceImpl::AnchorServiceImpl(AnchorEngine& engine, std::string bearer_token)
    : engine_(engine), bearer_token_(std::move(bearer_token)) {}

Status AnchorServiceImpl::admit(ServerContext* context) const {
  if (context->IsCancelled()) return Status(StatusCode::CANCELLED, "the client cancelled or its deadline passed");
  if (bearer_token_.empty()) return Status::OK;
  const auto& metadata = context->client_metadata();
  auto it = metadata.find("authorization");
  if (it == metadata.end()) {
    return Status(StatusCode::UNAUTHENTICATED, "authorization: missing 'Bearer <token>' metadata");
  }
  const std::string expected = "Bearer " + bearer_token_;
  // Constant-time over the expected length: the comparison must not leak how many bytes matched.
  unsigned char diff = it->second.size() == expected.size() ? 0 : 1;
  for (size_t i = 0; i < expected.size(); ++i) {
    diff |= static_cast<unsigned char>(expected[i] ^ (i < it->second.size() ? it->second.data()[i] : 0));
  }
  if (diff != 0) return Status(StatusCode::UNAUTHENTICATED, "authorization: token not accepted");
  return Status::OK;
}

// Each RPC: admit, then hand the request to the engine.
#define SPACEVLA_ADAPT(Method, Request, Response)                                             \
  Status AnchorServiceImpl::Method(ServerContext* context, const Request* req, Response* resp) { \
    if (Status s = admit(context); !s.ok()) return s;                                          \
    return engine_.Method(*req, resp);                                                         \
  }

SPACEVLA_ADAPT(CreateScene, v1::CreateSceneRequest, v1::Scene)
SPACEVLA_ADAPT(GetScene, v1::GetSceneRequest, v1::Scene)
SPACEVLA_ADAPT(ListScenes, v1::ListScenesRequest, v1::ListScenesResponse)
SPACEVLA_ADAPT(DeleteScene, v1::DeleteSceneRequest, v1::DeleteSceneResponse)
SPACEVLA_ADAPT(AddObject, v1::AddObjectRequest, v1::Scene)
SPACEVLA_ADAPT(SetObjectPoses, v1::SetObjectPosesRequest, v1::Scene)
SPACEVLA_ADAPT(SetStage, v1::SetStageRequest, v1::Scene)
SPACEVLA_ADAPT(CreateAnchor, v1::CreateAnchorRequest, v1::Anchor)
SPACEVLA_ADAPT(GetAnchor, v1::GetAnchorRequest, v1::Anchor)
SPACEVLA_ADAPT(ListAnchors, v1::ListAnchorsRequest, v1::ListAnchorsResponse)
SPACEVLA_ADAPT(UpdateAnchor, v1::UpdateAnchorRequest, v1::Anchor)
SPACEVLA_ADAPT(DeleteAnchor, v1::DeleteAnchorRequest, v1::DeleteAnchorResponse)
SPACEVLA_ADAPT(Raycast, v1::RaycastRequest, v1::RaycastResponse)
#undef SPACEVLA_ADAPT

Status AnchorServiceImpl::RenderMasks(ServerContext* context, const v1::RenderMasksRequest* req,
                                      v1::RenderMasksResponse* resp) {
  if (Status s = admit(context); !s.ok()) return s;
  // Long traces stop once the client has given up (cancelled, deadline passed, connection gone).
  return engine_.RenderMasks(*req, resp, [context] { return context->IsCancelled(); });
}

Status AnchorServiceImpl::WatchAnchors(ServerContext* context, const v1::WatchAnchorsRequest* req,
                                       grpc::ServerWriter<v1::AnchorEvent>* writer) {
  if (Status s = admit(context); !s.ok()) return s;
  std::vector<v1::AnchorEvent> events;
  std::shared_ptr<const EventJournal> journal;
  uint64_t sequence = 0;
  if (Status s = engine_.OpenWatch(*req, &events, &journal, &sequence); !s.ok()) return s;
  // Events wake the wait at once; the timeout only bounds how late a cancelled client is noticed
  // (the synchronous API has no cancellation callback).
  constexpr std::chrono::milliseconds kCancelCheck(100);
  while (true) {
    for (const v1::AnchorEvent& e : events) {
      if (!writer->Write(e)) return Status(StatusCode::CANCELLED, "the client closed the stream");
    }
    if (!events.empty()) sequence = std::max(sequence, events.back().sequence());
    events.clear();
    if (context->IsCancelled()) return Status(StatusCode::CANCELLED, "the client cancelled the stream");
    switch (journal->read_after(sequence, kCancelCheck, &events)) {
      case EventJournal::Read::kEvents:
      case EventJournal::Read::kTimeout:
        break;
      case EventJournal::Read::kFellBehind: {
        // Too slow a reader: say so, then start over from the current state.
        v1::WatchAnchorsRequest resume = *req;
        resume.set_stream_id(journal->stream_id());
        resume.set_resume_after_sequence(sequence);
        if (Status s = engine_.OpenWatch(resume, &events, &journal, &sequence); !s.ok()) return s;
        break;
      }
      case EventJournal::Read::kDeleted:
        return Status(StatusCode::NOT_FOUND, "scene_id: scene " + wire::quoted(req->scene_id()) + " was deleted");
      case EventJournal::Read::kShutdown:
        return Status(StatusCode::UNAVAILABLE, "the anchor server is shutting down");
    }
  }
}

namespace {
std::string read_text(const std::string& path, const char* what) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(std::string("cannot read ") + what + " '" + path + "'");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}
}  // namespace

AnchorServer::AnchorServer(AnchorEngine& engine, const ServerConfig& config)
    : engine_(engine), service_(std::make_unique<AnchorServiceImpl>(engine, config.bearer_token)) {
  grpc::EnableDefaultHealthCheckService(true);
  std::shared_ptr<grpc::ServerCredentials> credentials;
  if (!config.tls_cert_file.empty() || !config.tls_key_file.empty()) {
    if (config.tls_cert_file.empty() || config.tls_key_file.empty()) {
      throw std::runtime_error("TLS needs both a certificate and a key file");
    }
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back(
        {read_text(config.tls_key_file, "TLS key"), read_text(config.tls_cert_file, "TLS certificate")});
    credentials = grpc::SslServerCredentials(ssl);
  } else {
    credentials = grpc::InsecureServerCredentials();
  }
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config.listen_address, credentials, &port_);
  builder.RegisterService(service_.get());
  builder.SetMaxReceiveMessageSize(config.max_message_bytes);
  builder.SetMaxSendMessageSize(config.max_message_bytes);
  // Frames carry whole RGB images: 1 MiB HTTP/2 frames cut the per-frame work of a 224x224 round
  // trip by about a tenth (bench/bench_render_masks_grpc).
  builder.AddChannelArgument("grpc.http2.max_frame_size", 1 << 20);
  server_ = builder.BuildAndStart();
  if (!server_ || port_ == 0) throw std::runtime_error("cannot listen on '" + config.listen_address + "'");
  server_->GetHealthCheckService()->SetServingStatus("spacevla.v1.AnchorService", true);
}

AnchorServer::~AnchorServer() { Shutdown(); }

void AnchorServer::Shutdown() {
  if (stopped_) return;
  stopped_ = true;
  engine_.Shutdown();  // ends WatchAnchors loops
  server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
}

}  // namespace spacevla::anchor_server
