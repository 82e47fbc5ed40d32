#include "spacevla/policy/remote_policy.hpp"

#include <stdexcept>

#include "spacevla/policy/policy_wire.hpp"

namespace spacevla::policy {

std::chrono::system_clock::time_point grpc_deadline(Clock::time_point deadline, std::chrono::milliseconds cap) {
  const Clock::time_point now = Clock::now();
  const auto remaining = deadline <= now ? Clock::duration::zero() : deadline - now;  // no overflow at max()
  const auto wait = std::min<Clock::duration>(remaining, cap);
  return std::chrono::system_clock::now() + std::chrono::duration_cast<std::chrono::system_clock::duration>(wait);
}

RemotePolicy::RemotePolicy(const RemotePolicyOptions& options) : options_(options) {
  if (options_.target.empty()) throw std::invalid_argument("grpc: no target (host:port of a PolicyService)");
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options_.max_message_bytes);
  args.SetMaxSendMessageSize(options_.max_message_bytes);
  args.SetInt("grpc.http2.max_frame_size", 1 << 20);  // whole frames travel: fewer, larger HTTP/2 frames
  channel_ = grpc::CreateCustomChannel(options_.target, grpc::InsecureChannelCredentials(), args);
  stub_ = v1::PolicyService::NewStub(channel_);
}

bool RemotePolicy::wait_connected(std::chrono::milliseconds timeout) {
  return channel_->WaitForConnected(std::chrono::system_clock::now() + timeout);
}

PolicyOutput RemotePolicy::predict(const PolicyInput& input, Clock::time_point deadline) {
  const std::string who = "grpc: remote policy at " + options_.target;
  v1::PredictRequest request;
  to_proto(input, &request);
  v1::PredictResponse response;
  grpc::ClientContext context;
  context.set_deadline(grpc_deadline(deadline, options_.timeout));
  const grpc::Status status = stub_->Predict(&context, request, &response);
  if (!status.ok()) throw PolicyError(from_grpc_code(status.error_code()), who + ": " + status.error_message());
  PolicyOutput out;
  if (std::string e = from_proto(response, &out); !e.empty())
    throw PolicyError(PolicyErrorCode::kInternal, who + " sent a malformed reply: " + e);
  return out;
}

}  // namespace spacevla::policy
