#include "spacevla/loop/anchor_client.hpp"

#include "spacevla/wire/status_name.hpp"

namespace spacevla::loop {

std::string RpcError::code_name(grpc::StatusCode code) { return wire::status_code_name(code); }

AnchorClient::AnchorClient(const std::string& address, std::string token, std::chrono::milliseconds deadline)
    : token_(std::move(token)), deadline_(deadline) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  args.SetMaxSendMessageSize(64 << 20);
  args.SetInt("grpc.http2.max_frame_size", 1 << 20);  // see AnchorServer: images travel in few frames
  stub_ = v1::AnchorService::NewStub(grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
}

void AnchorClient::prepare(grpc::ClientContext* context, std::chrono::milliseconds deadline) const {
  context->set_deadline(std::chrono::system_clock::now() + (deadline.count() > 0 ? deadline : deadline_));
  if (!token_.empty()) context->AddMetadata("authorization", "Bearer " + token_);
}

}  // namespace spacevla::loop
