#include "spacevla/policy/action.hpp"

#include <cmath>
#include <cstdio>

namespace spacevla::policy {

namespace {
std::string format_value(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}
}  // namespace

double action_lower_bound(std::size_t i) {
  return i < 3 ? -kMaxAcceptedTranslation_m : i < 6 ? -kMaxAcceptedRotation_rad : kGripperClosed;
}
double action_upper_bound(std::size_t i) {
  return i < 3 ? kMaxAcceptedTranslation_m : i < 6 ? kMaxAcceptedRotation_rad : kGripperOpen;
}

std::string action_error(const double* values, std::size_t n) {
  if (values == nullptr && n > 0) return "action is a null pointer";
  if (n != kActionSize) {
    const std::string layout = " components, expected 7 [dx dy dz droll dpitch dyaw gripper]";
    if (n < kActionSize)
      return "action[" + std::to_string(n) + "] is missing: action has " + std::to_string(n) + layout;
    return "action[" + std::to_string(kActionSize) + "] = " + format_value(values[kActionSize]) +
           " is extra: action has " + std::to_string(n) + layout;
  }
  for (std::size_t i = 0; i < n; ++i)
    if (!std::isfinite(values[i])) return "action[" + std::to_string(i) + "] = " + format_value(values[i]) + " is not finite";
  for (std::size_t i = 0; i < kActionSize; ++i) {
    const double lo = action_lower_bound(i), hi = action_upper_bound(i);
    if (values[i] < lo || values[i] > hi) {
      char buf[160];
      std::snprintf(buf, sizeof(buf), "action[%zu] (%s) = %g is outside [%g, %g]%s", i, kActionComponentNames[i],
                    values[i], lo, hi, i < 3 ? " m" : i < 6 ? " rad" : " (0 closed, 1 open)");
      return buf;
    }
  }
  return {};
}

}  // namespace spacevla::policy
