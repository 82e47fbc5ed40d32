// The selection rules of the XR client, free of OpenXR and gRPC so they can be tested alone: the first
// select on an object makes the grasp anchor, the second (on an object or a support surface such as
// the table) the place anchor, undo removes the last one made; the ray starting to hit an object is a
// haptic cue.
#pragma once

#include <optional>
#include <set>
#include <string>
#include <vector>

#include "spacevla/v1/anchor.pb.h"
#include "spacevla/xr_client/anchor_link.hpp"

namespace spacevla::xr_client {

class Selection {
 public:
  // `support_objects`: ids that can carry a place anchor but are never grasped (the table).
  explicit Selection(std::set<std::string> support_objects) : support_(std::move(support_objects)) {}

  struct Decision {
    bool create = false;
    v1::AnchorKind kind = v1::ANCHOR_KIND_UNSPECIFIED;
    std::string message;  // why nothing is made, or what will be made
  };
  // What a select press means with the current ray hit.
  Decision on_select(const std::optional<RayHit>& hit) const;
  // The anchor the server made for the last decision.
  void made(const v1::Anchor& anchor) { made_.push_back(anchor); }
  // The anchor undo would remove (the last one made), if any.
  const v1::Anchor* undo_target() const { return made_.empty() ? nullptr : &made_.back(); }
  void undone() {
    if (!made_.empty()) made_.pop_back();
  }
  // Updates the hovered object; true when the ray has just started hitting an object (another one
  // than in the previous frame).
  bool update_hover(const std::optional<RayHit>& hit);
  const std::vector<v1::Anchor>& made() const { return made_; }
  bool is_support(const std::string& object_id) const { return support_.count(object_id) > 0; }

 private:
  std::set<std::string> support_;
  std::vector<v1::Anchor> made_;
  std::string hovered_;
};

}  // namespace spacevla::xr_client
