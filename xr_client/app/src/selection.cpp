#include "spacevla/xr_client/selection.hpp"

namespace spacevla::xr_client {

Selection::Decision Selection::on_select(const std::optional<RayHit>& hit) const {
  Decision d;
  if (made_.size() >= 2) {
    d.message = "both anchors are placed; undo to change them";
    return d;
  }
  if (!hit) {
    d.message = "the ray hits nothing; aim at " + std::string(made_.empty() ? "an object" : "an object or the table");
    return d;
  }
  if (made_.empty()) {
    if (is_support(hit->object_id)) {
      d.message = "the ray hits '" + hit->object_id + "', a support surface; aim at the object to grasp";
      return d;
    }
    d.create = true;
    d.kind = v1::GRASP;
    d.message = "grasp anchor on '" + hit->object_id + "'";
    return d;
  }
  d.create = true;
  d.kind = v1::PLACE;
  d.message = "place anchor on '" + hit->object_id + "'";
  return d;
}

bool Selection::update_hover(const std::optional<RayHit>& hit) {
  const std::string now = hit ? hit->object_id : std::string();
  const bool started = !now.empty() && now != hovered_;
  hovered_ = now;
  return started;
}

}  // namespace spacevla::xr_client
