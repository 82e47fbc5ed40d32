// The shared action type: layout, envelope and the messages that name a bad component.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "spacevla/policy/action.hpp"
#include "spacevla/policy/policy.hpp"

namespace sp = spacevla::policy;

TEST(Action, LayoutAndEnvelope) {
  EXPECT_EQ(sp::kActionSize, 7u);
  EXPECT_STREQ(sp::kActionComponentNames[sp::kDx], "dx");
  EXPECT_STREQ(sp::kActionComponentNames[sp::kDyaw], "dyaw");
  EXPECT_STREQ(sp::kActionComponentNames[sp::kGripper], "gripper");
  EXPECT_DOUBLE_EQ(sp::action_upper_bound(sp::kDz), 0.5);
  EXPECT_DOUBLE_EQ(sp::action_lower_bound(sp::kDx), -0.5);
  EXPECT_DOUBLE_EQ(sp::action_upper_bound(sp::kDpitch), M_PI);
  EXPECT_DOUBLE_EQ(sp::action_lower_bound(sp::kDroll), -M_PI);
  EXPECT_DOUBLE_EQ(sp::action_lower_bound(sp::kGripper), 0.0);
  EXPECT_DOUBLE_EQ(sp::action_upper_bound(sp::kGripper), 1.0);
}

TEST(Action, ValidActionsPass) {
  EXPECT_EQ(sp::action_error(sp::Action{0, 0, 0, 0, 0, 0, 1}), "");
  EXPECT_EQ(sp::action_error(sp::Action{0.5, -0.5, 0.5, M_PI, -M_PI, 0, 0}), "") << "the envelope is inclusive";
}

TEST(Action, BadComponentsAreNamed) {
  EXPECT_EQ(sp::action_error(sp::Action{0, 0, 0, 0, 0, 0, 2}), "action[6] (gripper) = 2 is outside [0, 1] (0 closed, 1 open)");
  EXPECT_EQ(sp::action_error(sp::Action{0, 0.6, 0, 0, 0, 0, 1}), "action[1] (dy) = 0.6 is outside [-0.5, 0.5] m");
  EXPECT_EQ(sp::action_error(sp::Action{0, 0, 0, 0, 0, -4, 1}), "action[5] (dyaw) = -4 is outside [-3.14159, 3.14159] rad");
  EXPECT_EQ(sp::action_error(sp::Action{0, 0, std::nan(""), 0, 0, 0, 1}), "action[2] = nan is not finite");
  const double six[6] = {0, 0, 0, 0, 0, 0};
  EXPECT_EQ(sp::action_error(six, 6), "action[6] is missing: action has 6 components, expected 7 [dx dy dz droll dpitch dyaw gripper]");
  const double eight[8] = {0, 0, 0, 0, 0, 0, 1, 0.25};
  EXPECT_EQ(sp::action_error(eight, 8), "action[7] = 0.25 is extra: action has 8 components, expected 7 [dx dy dz droll dpitch dyaw gripper]");
}

TEST(Action, FinalizeClampsOnlyHalfABinOfGripper) {
  sp::PolicyOutput out;
  out.action = {0.01, 0, 0, 0, 0, 0, -1e-17};
  sp::finalize_output("test", out);
  EXPECT_EQ(out.action[sp::kGripper], 0.0);
  out.action[sp::kGripper] = 1.0 + 0.5 / 255.0;
  sp::finalize_output("test", out);
  EXPECT_EQ(out.action[sp::kGripper], 1.0);

  out.action[sp::kGripper] = -0.5;  // another convention's "closed" (-1..1): a bug, reported
  try {
    sp::finalize_output("openvla-rest", out);
    FAIL() << "a gripper of -0.5 must not pass";
  } catch (const sp::PolicyError& e) {
    EXPECT_EQ(e.code(), sp::PolicyErrorCode::kInternal);
    EXPECT_STREQ(e.what(), "openvla-rest: predicted action: action[6] (gripper) = -0.5 is outside [0, 1] (0 closed, 1 open)");
  }
}

TEST(Action, FinalizeChecksTheChunk) {
  sp::PolicyOutput out;
  out.action = {0.01, 0, 0, 0, 0, 0, 1};
  out.chunk = {out.action, {0, 0, 0.7, 0, 0, 0, 1}};
  try {
    sp::finalize_output("p", out);
    FAIL();
  } catch (const sp::PolicyError& e) {
    EXPECT_STREQ(e.what(), "p: predicted chunk[1]: action[2] (dz) = 0.7 is outside [-0.5, 0.5] m");
  }
  out.chunk = {{0.02, 0, 0, 0, 0, 0, 1}};
  EXPECT_THROW(sp::finalize_output("p", out), sp::PolicyError) << "chunk[0] must be the action";
}
