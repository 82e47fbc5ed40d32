// spacevla.v1.PolicyService as a thin adapter over any Policy, plus the standard grpc.health.v1 service
// ("spacevla.v1.PolicyService" SERVING), message-size limits and deadlines.
//
// Predict: the request is validated first (INVALID_ARGUMENT naming the field: image size and encoding,
// depth, empty instruction, robot state, stage); the unnorm_key is checked against the dataset
// statistics the server was given (or the keys the policy reports), an empty key resolving to the only
// one; a call whose deadline has passed is DEADLINE_EXCEEDED without running the policy; the policy
// gets the caller's deadline (or now + default_timeout when the caller set none). PolicyErrors map to
// their status codes; the reply's action is checked against the envelope once more.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <optional>
#include <string>

#include "spacevla/policy/dataset_statistics.hpp"
#include "spacevla/policy/policy.hpp"
#include "spacevla/policy/policy_wire.hpp"
#include "spacevla/v1/policy.grpc.pb.h"

namespace spacevla::policy {

struct PolicyServiceOptions {
  InputLimits limits;
  std::optional<DatasetStatistics> stats;            // its keys are the accepted unnorm_keys
  std::chrono::milliseconds default_timeout{10000};  // when a call carries no deadline
};

class PolicyServiceImpl final : public v1::PolicyService::Service {
 public:
  PolicyServiceImpl(Policy& policy, PolicyServiceOptions options);
  grpc::Status Predict(grpc::ServerContext* context, const v1::PredictRequest* request,
                       v1::PredictResponse* response) override;

 private:
  // Empty on success (input->unnorm_key resolved), else the INVALID_ARGUMENT message.
  std::string check_unnorm_key(PolicyInput* input) const;

  Policy& policy_;
  PolicyServiceOptions options_;
  std::vector<std::string> policy_keys_;
};

struct PolicyServerConfig {
  std::string listen_address = "127.0.0.1:50053";  // port 0 picks a free port
  int max_message_bytes = 64 << 20;                // both directions
};

class PolicyServer {
 public:
  // Throws std::runtime_error when the address cannot be bound.
  PolicyServer(Policy& policy, PolicyServiceOptions options, const PolicyServerConfig& config);
  ~PolicyServer();
  int port() const { return port_; }
  void Wait() { server_->Wait(); }
  void Shutdown();

 private:
  std::unique_ptr<PolicyServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  bool stopped_ = false;
};

}  // namespace spacevla::policy
