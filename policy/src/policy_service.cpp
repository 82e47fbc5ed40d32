#include "spacevla/policy/policy_service.hpp"

#include <grpcpp/health_check_service_interface.h>

#include <algorithm>

namespace spacevla::policy {

using grpc::Status;
using grpc::StatusCode;

PolicyServiceImpl::PolicyServiceImpl(Policy& policy, PolicyServiceOptions options)
    : policy_(policy), options_(std::move(options)), policy_keys_(policy.unnorm_keys()) {}

std::string PolicyServiceImpl::check_unnorm_key(PolicyInput* input) const {
  if (options_.stats) {
    try {
      input->unnorm_key = options_.stats->resolve(input->unnorm_key);
    } catch (const UnknownUnnormKeyError& e) {
      return e.what();  // starts with the field: "unnorm_key ..."
    }
    return {};
  }
  if (policy_keys_.empty()) return {};  // the policy (or its remote model) decides
  if (input->unnorm_key.empty() && policy_keys_.size() == 1) {
    input->unnorm_key = policy_keys_.front();
    return {};
  }
  if (std::find(policy_keys_.begin(), policy_keys_.end(), input->unnorm_key) != policy_keys_.end()) return {};
  std::string known;
  for (const std::string& k : policy_keys_) known += (known.empty() ? "'" : ", '") + k + "'";
  const std::string shown = input->unnorm_key.size() > 64 ? input->unnorm_key.substr(0, 64) + "..." : input->unnorm_key;
  return "unnorm_key '" + shown + "' is not one of policy " + policy_.name() + "'s keys (" + known + ")";
}

Status PolicyServiceImpl::Predict(grpc::ServerContext* context, const v1::PredictRequest* request,
                                  v1::PredictResponse* response) {
  PolicyInput input;
  if (std::string e = from_proto(*request, options_.limits, &input); !e.empty()) return Status(StatusCode::INVALID_ARGUMENT, e);
  if (std::string e = check_unnorm_key(&input); !e.empty()) return Status(StatusCode::INVALID_ARGUMENT, e);

  // The caller's deadline on the steady clock (gRPC reports an infinite one as a far-future time).
  const auto now_system = std::chrono::system_clock::now();
  const auto caller = context->deadline();
  Clock::time_point deadline = Clock::now() + options_.default_timeout;
  if (caller < now_system + std::chrono::hours(24 * 365)) {
    if (caller <= now_system) return Status(StatusCode::DEADLINE_EXCEEDED, "Predict: the call's deadline passed before the policy ran");
    deadline = std::min(deadline, Clock::now() + std::chrono::duration_cast<Clock::duration>(caller - now_system));
  }
  if (context->IsCancelled()) return Status(StatusCode::CANCELLED, "Predict: cancelled by the client");
  try {
    PolicyOutput out = policy_.predict(input, deadline);
    finalize_output("policy " + policy_.name(), out);
    to_proto(out, response);
  } catch (const PolicyError& e) {
    return to_grpc_status(e);
  } catch (const std::exception& e) {
    return Status(StatusCode::INTERNAL, "policy " + policy_.name() + " failed: " + e.what());
  }
  return Status::OK;
}

PolicyServer::PolicyServer(Policy& policy, PolicyServiceOptions options, const PolicyServerConfig& config)
    : service_(std::make_unique<PolicyServiceImpl>(policy, std::move(options))) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config.listen_address, grpc::InsecureServerCredentials(), &port_);
  builder.RegisterService(service_.get());
  builder.SetMaxReceiveMessageSize(config.max_message_bytes);
  builder.SetMaxSendMessageSize(config.max_message_bytes);
  // Requests carry whole frames: 1 MiB HTTP/2 frames, as the anchor server uses.
  builder.AddChannelArgument("grpc.http2.max_frame_size", 1 << 20);
  server_ = builder.BuildAndStart();
  if (!server_ || port_ == 0) throw std::runtime_error("cannot listen on '" + config.listen_address + "'");
  server_->GetHealthCheckService()->SetServingStatus("spacevla.v1.PolicyService", true);
}

PolicyServer::~PolicyServer() { Shutdown(); }

void PolicyServer::Shutdown() {
  if (stopped_) return;
  stopped_ = true;
  server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
}

}  // namespace spacevla::policy
