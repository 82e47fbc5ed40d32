#include "spacevla/policy/policy.hpp"

#include <algorithm>

namespace spacevla::policy {

const char* to_string(TaskStage stage) { return stage == TaskStage::kPostGrasp ? "POST_GRASP" : "PRE_GRASP"; }

namespace {
// Half of one of OpenVLA's 255 bin intervals on [-1, 1] (see action_tokenizer.hpp).
constexpr double kGripperSlack = 1.0 / 255.0;

void finalize_action(const std::string& who, const std::string& what, Action& a) {
  double& g = a[kGripper];
  if (g < kGripperClosed && g >= kGripperClosed - kGripperSlack) g = kGripperClosed;
  if (g > kGripperOpen && g <= kGripperOpen + kGripperSlack) g = kGripperOpen;
  const std::string error = action_error(a);
  if (!error.empty()) throw PolicyError(PolicyErrorCode::kInternal, who + ": " + what + ": " + error);
}
}  // namespace

void finalize_output(const std::string& who, PolicyOutput& out) {
  finalize_action(who, "predicted action", out.action);
  for (std::size_t k = 0; k < out.chunk.size(); ++k)
    finalize_action(who, "predicted chunk[" + std::to_string(k) + "]", out.chunk[k]);
  if (!out.chunk.empty() && out.chunk.front() != out.action)
    throw PolicyError(PolicyErrorCode::kInternal, who + ": predicted chunk[0] differs from the predicted action");
}

}  // namespace spacevla::policy
