// The selection rules alone: grasp first (never on a support surface), then place, undo the last.
#include <gtest/gtest.h>

#include "spacevla/xr_client/selection.hpp"

namespace {

using namespace spacevla::xr_client;
namespace v1 = spacevla::v1;

std::optional<RayHit> hit(const std::string& object_id) { return RayHit{object_id, {0, 0, 0}, {0, 0, 0}, 0.3}; }
v1::Anchor anchor(const std::string& id, v1::AnchorKind kind) {
  v1::Anchor a;
  a.set_anchor_id(id);
  a.set_kind(kind);
  return a;
}

TEST(SelectionTest, GraspThenPlaceThenNothing) {
  Selection s({"table"});
  EXPECT_FALSE(s.on_select(std::nullopt).create);
  const auto on_table = s.on_select(hit("table"));
  EXPECT_FALSE(on_table.create);
  EXPECT_NE(on_table.message.find("support surface"), std::string::npos) << on_table.message;
  const auto grasp = s.on_select(hit("mug"));
  ASSERT_TRUE(grasp.create);
  EXPECT_EQ(grasp.kind, v1::GRASP);
  s.made(anchor("g", v1::GRASP));
  const auto place = s.on_select(hit("table"));  // the table carries place anchors
  ASSERT_TRUE(place.create);
  EXPECT_EQ(place.kind, v1::PLACE);
  s.made(anchor("p", v1::PLACE));
  const auto third = s.on_select(hit("mug"));
  EXPECT_FALSE(third.create);
  EXPECT_NE(third.message.find("undo"), std::string::npos) << third.message;
  ASSERT_NE(s.undo_target(), nullptr);
  EXPECT_EQ(s.undo_target()->anchor_id(), "p");
  s.undone();
  EXPECT_EQ(s.on_select(hit("pot")).kind, v1::PLACE);  // place again, on another object this time
  s.undone();
  s.undone();  // more undos than anchors are harmless
  EXPECT_EQ(s.undo_target(), nullptr);
  EXPECT_EQ(s.on_select(hit("mug")).kind, v1::GRASP);
}

TEST(SelectionTest, HoverCueWhenTheRayStartsHittingAnObject) {
  Selection s({"table"});
  EXPECT_TRUE(s.update_hover(hit("mug")));
  EXPECT_FALSE(s.update_hover(hit("mug")));  // still the same object
  EXPECT_TRUE(s.update_hover(hit("table")));
  EXPECT_FALSE(s.update_hover(std::nullopt));
  EXPECT_TRUE(s.update_hover(hit("table")));  // back on it after a miss
}

}  // namespace
