// `hold`: the null policy. It keeps the tool where it is (zero translation and rotation) with a fixed
// gripper command, whatever it sees. Use: the lower reference of an evaluation (what doing nothing
// scores), a plumbing check for the episode runner, and the measured policy of bench_policy (its
// compute is nil, so what is measured is the transport).
#pragma once

#include "spacevla/policy/policy.hpp"

namespace spacevla::policy {

class HoldPolicy final : public Policy {
 public:
  // Throws std::invalid_argument unless gripper is in [0, 1].
  explicit HoldPolicy(double gripper = kGripperOpen);
  PolicyOutput predict(const PolicyInput& input, Clock::time_point deadline) override;
  using Policy::predict;
  std::string name() const override { return "hold"; }

 private:
  double gripper_;
};

}  // namespace spacevla::policy
