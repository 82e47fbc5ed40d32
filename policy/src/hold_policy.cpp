#include "spacevla/policy/hold_policy.hpp"

#include <stdexcept>

namespace spacevla::policy {

HoldPolicy::HoldPolicy(double gripper) : gripper_(gripper) {
  if (!(gripper >= kGripperClosed && gripper <= kGripperOpen))
    throw std::invalid_argument("hold: gripper " + std::to_string(gripper) + " is outside [0 closed, 1 open]");
}

PolicyOutput HoldPolicy::predict(const PolicyInput&, Clock::time_point deadline) {
  const Clock::time_point start = Clock::now();
  if (start > deadline) throw PolicyError(PolicyErrorCode::kDeadlineExceeded, "hold: the deadline passed before the call");
  PolicyOutput out;
  out.action = {0, 0, 0, 0, 0, 0, gripper_};
  out.inference_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  return out;
}

}  // namespace spacevla::policy
