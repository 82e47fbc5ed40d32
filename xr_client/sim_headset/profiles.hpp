// What the simulated controller offers: path syntax rules, the interaction profiles it understands
// (the four the SpaceVLA app suggests bindings for), and which trace input drives each source.
#pragma once

#include <string>
#include <vector>

namespace spacevla::sim_headset {

// OpenXR path syntax (spec 6.2 "Well-Formed Path Strings"): starts with '/', segments of
// [a-z0-9-_.] that are not all dots, no empty segment, no trailing '/'.
bool well_formed_path(const std::string& path);
// Action and action-set names: non-empty, [a-z0-9-_.] only.
bool well_formed_name(const std::string& name);

// What a bound input source reads from the trace.
enum class SourceKind { kNone, kSelect, kUndo, kAimPose, kGripPose, kHaptic };

struct InteractionProfile {
  std::string path;                     // "/interaction_profiles/khr/simple_controller"
  std::vector<std::string> components;  // "/user/hand/right/input/select/click", ... (both hands)
};

const std::vector<InteractionProfile>& interaction_profiles();
const InteractionProfile* find_profile(const std::string& path);
// A binding path is valid for a profile when it names one of its components or an identifier above
// components (".../input/trigger" for ".../input/trigger/value").
bool profile_accepts(const InteractionProfile& profile, const std::string& binding_path);
// The trace input behind a binding path (right hand only: the trace carries one controller).
SourceKind source_kind(const std::string& binding_path);
// "Right Hand Trigger Value" style names for xrGetInputSourceLocalizedName.
std::string localized_name(const std::string& binding_path);

}  // namespace spacevla::sim_headset
