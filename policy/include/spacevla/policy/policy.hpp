// The one interface every policy backend implements. The episode runner calls it in-process (a
// backend object) or over gRPC (RemotePolicy, the same interface); policy_server serves any of them
// as spacevla.v1.PolicyService. MuJoCo-free and gRPC-free.
#pragma once

#include <chrono>
#include <stdexcept>
#include <string>
#include <vector>

#include "spacevla/policy/action.hpp"
#include "spacevla/policy/policy_input.hpp"

namespace spacevla::policy {

using Clock = std::chrono::steady_clock;

// What went wrong, in gRPC's terms (the service maps it 1:1 to a status code).
enum class PolicyErrorCode {
  kInvalidArgument,     // the input is malformed; the message names the field
  kFailedPrecondition,  // the policy cannot serve this input in its current configuration
  kDeadlineExceeded,    // no prediction before the deadline
  kUnavailable,         // an upstream model server cannot be reached (retry may help)
  kUnknown,             // an upstream server reported a failure of its own
  kInternal,            // the policy produced something invalid (e.g. an action outside the envelope)
};

class PolicyError : public std::runtime_error {
 public:
  PolicyError(PolicyErrorCode code, const std::string& message) : std::runtime_error(message), code_(code) {}
  PolicyErrorCode code() const { return code_; }

 private:
  PolicyErrorCode code_;
};

struct PolicyOutput {
  Action action{};        // to execute now; valid (action_error() is empty)
  ActionChunk chunk;      // optional: chunk[0] == action; empty for single-step policies
  double inference_ms = 0;  // the backend's own time for this prediction (model or upstream call)
};

class Policy {
 public:
  virtual ~Policy() = default;

  // One prediction. Throws PolicyError (never returns an invalid action). `deadline` bounds the whole
  // call; backends with a remote part pass the remaining time on. May be called from several threads:
  // implementations serialise what they must.
  virtual PolicyOutput predict(const PolicyInput& input, Clock::time_point deadline) = 0;
  PolicyOutput predict(const PolicyInput& input) { return predict(input, Clock::time_point::max()); }

  // Backend name as the registry knows it ("hold", "openvla-rest", "grpc", ...).
  virtual std::string name() const = 0;

  // The unnorm_keys this policy can un-normalise with. Empty: it does not know (a remote model
  // decides), so callers do not check.
  virtual std::vector<std::string> unnorm_keys() const { return {}; }
  // Whether predict() needs PolicyInput::depth_m (a model trained with depth): the episode runner's
  // PolicySource then sends it whatever its options say.
  virtual bool wants_depth() const { return false; }
};

// Makes a backend's output safe to hand on: gripper values within half an OpenVLA bin (1/255) outside
// [0, 1] are clamped into it (tokenized policies decode to bin centres, and the centre nearest 0 can be
// -1e-17); anything else outside the envelope, a non-finite value, or a chunk whose first action is
// not `action` is a PolicyError(kInternal) that starts with `who`.
void finalize_output(const std::string& who, PolicyOutput& out);

}  // namespace spacevla::policy
