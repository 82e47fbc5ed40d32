// The 7-DoF action every side shares (simulator, policy, episode runner, datasets): its size, layout,
// units and accepted envelope, decided here once (docs/DESIGN.md §4). MuJoCo-free on purpose: the
// policy side must build without the simulator.
//
// Layout [dx dy dz droll dpitch dyaw gripper]:
//   * dx dy dz: TCP translation for this control step, metres, WORLD frame;
//   * droll dpitch dyaw: rotation deltas, radians, extrinsic roll-pitch-yaw about the fixed WORLD x, y,
//     z axes (roll first), pivoting about the TCP point;
//   * gripper: width command in [0 = closed, 1 = open] (OpenVLA's convention), absolute, not a delta.
//
// Accepted envelope: |dx|, |dy|, |dz| <= 0.5 m, |droll|, |dpitch|, |dyaw| <= pi rad, gripper in [0, 1].
// Beyond it an action is a bug in its sender (a unit mix-up, an unnormalised network output) and is
// reported, not clamped: the simulator's controller (sim_backend/control) validates with action_error()
// too, so the envelope lives here only. The controller's per-step clamps (0.05 m, 0.25 rad by default)
// are its own business, inside this envelope.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

namespace spacevla::policy {

inline constexpr std::size_t kActionSize = 7;
using Action = std::array<double, kActionSize>;  // [dx dy dz droll dpitch dyaw gripper]

// Indices into an Action.
enum ActionIndex : std::size_t { kDx = 0, kDy, kDz, kDroll, kDpitch, kDyaw, kGripper };
inline constexpr std::array<const char*, kActionSize> kActionComponentNames = {"dx",   "dy",     "dz",     "droll",
                                                                               "dpitch", "dyaw", "gripper"};

inline constexpr double kMaxAcceptedTranslation_m = 0.5;                     // per component
inline constexpr double kMaxAcceptedRotation_rad = 3.14159265358979323846;  // per component (pi)
inline constexpr double kGripperClosed = 0.0;
inline constexpr double kGripperOpen = 1.0;
// How a gripper command in [0, 1] reads as a binary one (policies snap to it, labels and traces read
// it): open from halfway.
inline constexpr bool gripper_commands_open(double gripper) { return gripper >= 0.5; }

// The accepted range [lo, hi] of component i (i < kActionSize).
double action_lower_bound(std::size_t i);
double action_upper_bound(std::size_t i);

// Empty when `values` (n components) is a valid action; otherwise a message naming the first bad
// component, e.g. "action[6] (gripper) = 2 is outside [0, 1] (0 closed, 1 open)",
// "action[2] = nan is not finite", "action[6] is missing: action has 6 components, expected 7 [dx dy dz
// droll dpitch dyaw gripper]" (the controller's wording, so callers see one message whoever checks).
std::string action_error(const double* values, std::size_t n);
inline std::string action_error(const Action& a) { return action_error(a.data(), a.size()); }

// A chunk of consecutive future actions predicted at one step (ACT-style chunking): chunk[0] is the
// action for the current step, chunk[k] the one k control steps later. Never empty when produced.
using ActionChunk = std::vector<Action>;

}  // namespace spacevla::policy
