#include "profiles.hpp"

#include <cctype>

namespace spacevla::sim_headset {
namespace {

bool name_char(char c) { return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' || c == '_' || c == '.'; }

bool starts_with(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }

InteractionProfile make(const std::string& path, const std::vector<std::string>& both,
                        const std::vector<std::string>& left_only, const std::vector<std::string>& right_only) {
  InteractionProfile p;
  p.path = path;
  for (const char* hand : {"/user/hand/left/", "/user/hand/right/"}) {
    for (const auto& c : both) p.components.push_back(hand + c);
  }
  for (const auto& c : left_only) p.components.push_back("/user/hand/left/" + c);
  for (const auto& c : right_only) p.components.push_back("/user/hand/right/" + c);
  return p;
}

}  // namespace

bool well_formed_path(const std::string& path) {
  if (path.size() < 2 || path.front() != '/' || path.back() == '/') return false;
  size_t start = 1;
  while (start <= path.size()) {
    size_t end = path.find('/', start);
    if (end == std::string::npos) end = path.size();
    if (end == start) return false;  // empty segment
    bool all_dots = true;
    for (size_t i = start; i < end; ++i) {
      if (!name_char(path[i])) return false;
      if (path[i] != '.') all_dots = false;
    }
    if (all_dots) return false;
    start = end + 1;
  }
  return true;
}

bool well_formed_name(const std::string& name) {
  if (name.empty()) return false;
  for (char c : name) {
    if (!name_char(c)) return false;
  }
  return true;
}

const std::vector<InteractionProfile>& interaction_profiles() {
  static const std::vector<InteractionProfile> profiles = {
      make("/interaction_profiles/khr/simple_controller",
           {"input/select/click", "input/menu/click", "input/grip/pose", "input/aim/pose", "output/haptic"}, {}, {}),
      make("/interaction_profiles/oculus/touch_controller",
           {"input/squeeze/value", "input/trigger/value", "input/trigger/touch", "input/thumbstick",
            "input/thumbstick/x", "input/thumbstick/y", "input/thumbstick/click", "input/thumbstick/touch",
            "input/thumbrest/touch", "input/grip/pose", "input/aim/pose", "output/haptic"},
           {"input/x/click", "input/x/touch", "input/y/click", "input/y/touch", "input/menu/click"},
           {"input/a/click", "input/a/touch", "input/b/click", "input/b/touch", "input/system/click"}),
      make("/interaction_profiles/valve/index_controller",
           {"input/system/click", "input/system/touch", "input/a/click", "input/a/touch", "input/b/click",
            "input/b/touch", "input/squeeze/value", "input/squeeze/force", "input/trigger/click",
            "input/trigger/value", "input/trigger/touch", "input/thumbstick", "input/thumbstick/x",
            "input/thumbstick/y", "input/thumbstick/click", "input/thumbstick/touch", "input/trackpad",
            "input/trackpad/x", "input/trackpad/y", "input/trackpad/force", "input/trackpad/touch",
            "input/grip/pose", "input/aim/pose", "output/haptic"},
           {}, {}),
      make("/interaction_profiles/htc/vive_controller",
           {"input/system/click", "input/squeeze/click", "input/menu/click", "input/trigger/click",
            "input/trigger/value", "input/trackpad", "input/trackpad/x", "input/trackpad/y", "input/trackpad/click",
            "input/trackpad/touch", "input/grip/pose", "input/aim/pose", "output/haptic"},
           {}, {}),
  };
  return profiles;
}

const InteractionProfile* find_profile(const std::string& path) {
  for (const auto& p : interaction_profiles()) {
    if (p.path == path) return &p;
  }
  return nullptr;
}

bool profile_accepts(const InteractionProfile& profile, const std::string& binding_path) {
  for (const auto& c : profile.components) {
    if (c == binding_path) return true;
    // An identifier above components: ".../input/trigger" stands for its value/click.
    if (starts_with(c, binding_path + "/") && binding_path.find("/input/") != std::string::npos) return true;
  }
  return false;
}

SourceKind source_kind(const std::string& binding_path) {
  const std::string right = "/user/hand/right/";
  if (!starts_with(binding_path, right)) return SourceKind::kNone;
  const std::string c = binding_path.substr(right.size());
  if (c == "output/haptic") return SourceKind::kHaptic;
  if (c == "input/aim/pose") return SourceKind::kAimPose;
  if (c == "input/grip/pose") return SourceKind::kGripPose;
  if (starts_with(c, "input/select") || c == "input/trigger" || c == "input/trigger/value" ||
      c == "input/trigger/click")
    return SourceKind::kSelect;
  if (starts_with(c, "input/menu") || c == "input/b" || c == "input/b/click") return SourceKind::kUndo;
  return SourceKind::kNone;
}

std::string localized_name(const std::string& binding_path) {
  std::string out;
  bool cap = true;
  for (char c : binding_path.substr(binding_path.find("/user/") == 0 ? 6 : 0)) {
    if (c == '/' || c == '_') {
      if (!out.empty() && out.back() != ' ') out += ' ';
      cap = true;
      continue;
    }
    out += cap ? static_cast<char>(std::toupper(static_cast<unsigned char>(c))) : c;
    cap = false;
  }
  // "Hand Right Input Select Click" reads better without the "Input" / "Output" words.
  for (const char* word : {"Input ", "Output "}) {
    const size_t at = out.find(word);
    if (at != std::string::npos) out.erase(at, std::string(word).size());
  }
  return out;
}

}  // namespace spacevla::sim_headset
