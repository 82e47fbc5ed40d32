// The simulated headset's trace format and path rules, without the loader.
#include <gtest/gtest.h>

#include "profiles.hpp"
#include "trace.hpp"

namespace {

using spacevla::sim_headset::Trace;
using spacevla::sim_headset::TraceError;
namespace sh = spacevla::sim_headset;

const char* kGood =
    "# comment\n"
    "\n"
    "0.0  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 1 0 0 0  0 0 1   # trailing comment\n"
    "0.5  0 1.6 0 1 0 0 0   0.4 1.2 -0.2 0 1 0 0  1 0 1\n"
    "1.0  0 1.6 0 1 0 0 0   0.5 1.2 -0.2 1 0 0 0  0 1 0\n";

TEST(TraceTest, ParsesAndHoldsValuesBetweenSamples) {
  const Trace t = Trace::parse(kGood, "good.txt");
  ASSERT_EQ(t.samples().size(), 3u);
  EXPECT_TRUE(t.has_end());
  EXPECT_DOUBLE_EQ(t.end_s(), 1.0);
  EXPECT_DOUBLE_EQ(t.at(-1.0).T_stage_aim.translation().x(), 0.3);  // before the start: the first sample
  EXPECT_DOUBLE_EQ(t.at(0.49).T_stage_aim.translation().x(), 0.3);
  EXPECT_DOUBLE_EQ(t.at(0.5).T_stage_aim.translation().x(), 0.4);
  EXPECT_TRUE(t.at(0.7).select);
  EXPECT_FALSE(t.at(0.7).undo);
  EXPECT_TRUE(t.at(5.0).undo);
  EXPECT_FALSE(t.at(5.0).tracked);
  // qw qx qy qz = 0 1 0 0: 180 degrees about x.
  EXPECT_NEAR((t.at(0.6).T_stage_aim.linear() * Eigen::Vector3d(0, 0, -1)).z(), 1.0, 1e-12);
  // A written line reads back the same.
  const Trace again = Trace::parse(sh::format_trace_line(t.samples()[1]), "again");
  EXPECT_TRUE(again.samples()[0].T_stage_aim.isApprox(t.samples()[1].T_stage_aim, 1e-9));
  EXPECT_TRUE(again.samples()[0].select);
}

void expect_error(const std::string& text, int line, const std::string& needle) {
  try {
    Trace::parse(text, "t.txt");
    ADD_FAILURE() << "parsed: " << text;
  } catch (const TraceError& e) {
    EXPECT_EQ(e.line, line) << e.what();
    EXPECT_NE(std::string(e.what()).find("t.txt:" + std::to_string(line) + ": "), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(TraceTest, MalformedLinesAreNamed) {
  const std::string ok = "0.0  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 1 0 0 0  0 0 1\n";
  expect_error(ok + "0.1  0 1.6 0 1 0 0 0\n", 2, "expected 18 values");
  expect_error(ok + "0.1  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 1 0 0 0  0 0 yes\n", 2, "column 18, tracked");
  expect_error(ok + "0.1  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 2 0 0 0  0 0 1\n", 2, "aim quaternion");
  expect_error(ok + "0.0  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 1 0 0 0  0 0 1\n", 2, "does not increase");
  expect_error(ok + "0.1  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 1 0 0 0  2 0 1\n", 2, "select (column 16)");
  expect_error("# nothing\n", 1, "no samples");
  expect_error("-1  0 1.6 0 1 0 0 0   0.3 1.2 -0.2 1 0 0 0  0 0 1\n", 1, "expected >= 0");
  EXPECT_THROW(Trace::load("/nonexistent/trace.txt"), TraceError);
}

TEST(ProfilesTest, PathSyntaxAndBindings) {
  EXPECT_TRUE(sh::well_formed_path("/user/hand/right/input/select/click"));
  EXPECT_FALSE(sh::well_formed_path("user/hand"));
  EXPECT_FALSE(sh::well_formed_path("/user//hand"));
  EXPECT_FALSE(sh::well_formed_path("/user/hand/"));
  EXPECT_FALSE(sh::well_formed_path("/user/../hand"));
  EXPECT_FALSE(sh::well_formed_path("/User"));
  const auto* touch = sh::find_profile("/interaction_profiles/oculus/touch_controller");
  ASSERT_NE(touch, nullptr);
  EXPECT_TRUE(sh::profile_accepts(*touch, "/user/hand/right/input/trigger/value"));
  EXPECT_TRUE(sh::profile_accepts(*touch, "/user/hand/right/input/trigger"));  // identifier above components
  EXPECT_TRUE(sh::profile_accepts(*touch, "/user/hand/right/input/b/click"));
  EXPECT_FALSE(sh::profile_accepts(*touch, "/user/hand/left/input/b/click"));  // x/y on the left
  EXPECT_FALSE(sh::profile_accepts(*touch, "/user/hand/right/input/select/click"));
  EXPECT_EQ(sh::source_kind("/user/hand/right/input/trigger/value"), sh::SourceKind::kSelect);
  EXPECT_EQ(sh::source_kind("/user/hand/right/input/b/click"), sh::SourceKind::kUndo);
  EXPECT_EQ(sh::source_kind("/user/hand/left/input/trigger/value"), sh::SourceKind::kNone);
  EXPECT_EQ(sh::interaction_profiles().size(), 4u);
  EXPECT_EQ(sh::localized_name("/user/hand/right/input/trigger/value"), "Hand Right Trigger Value");
}

}  // namespace
