// `grpc`: a Policy that forwards to any remote spacevla.v1.PolicyService (another policy_server, the
// example Python server in examples/python/policy_server.py, a lab's own model server). The episode
// runner uses it to call a policy over gRPC through the same interface as an in-process one.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <string>

#include "spacevla/policy/policy.hpp"
#include "spacevla/v1/policy.grpc.pb.h"

namespace spacevla::policy {

struct RemotePolicyOptions {
  std::string target;                          // host:port of the PolicyService
  std::chrono::milliseconds timeout{10000};    // per Predict, when the caller's deadline is later
  int max_message_bytes = 64 << 20;            // both directions
};

class RemotePolicy final : public Policy {
 public:
  // Throws std::invalid_argument for an empty target. Connects lazily (the first predict).
  explicit RemotePolicy(const RemotePolicyOptions& options);
  // Remote statuses come back as PolicyError with the matching code and a message that starts
  // "grpc: remote policy at <target>: "; a malformed reply (wrong action size, outside the envelope)
  // is kInternal naming the field.
  PolicyOutput predict(const PolicyInput& input, Clock::time_point deadline) override;
  using Policy::predict;
  std::string name() const override { return "grpc"; }

  // Waits for the channel to connect; false when it does not within `timeout`.
  bool wait_connected(std::chrono::milliseconds timeout);

 private:
  RemotePolicyOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::PolicyService::Stub> stub_;
};

// steady-clock deadline -> the system-clock one gRPC wants, capped at now + cap.
std::chrono::system_clock::time_point grpc_deadline(Clock::time_point deadline, std::chrono::milliseconds cap);

}  // namespace spacevla::policy
