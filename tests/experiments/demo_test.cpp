// A short run of the main job: a broken demo fails CI.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "demo.hpp"

namespace fs = std::filesystem;
using spacevla::experiments::DemoOptions;
using spacevla::experiments::run_demo;

namespace {

DemoOptions short_demo(const std::string& name) {
  DemoOptions o;
  o.out_dir = (fs::temp_directory_path() / ("spacevla_demo_test_" + name)).string();
  fs::remove_all(o.out_dir);
  o.assets_dir = SPACEVLA_ASSETS_DIR;
  o.frames = 6;
  o.width = 200;
  o.height = 150;
  return o;
}

nlohmann::json read_summary(const DemoOptions& o) {
  std::ifstream in(fs::path(o.out_dir) / "summary.json");
  return nlohmann::json::parse(in);
}

}  // namespace

TEST(Demo, WritesFramesContactSheetAndMaskStatistics) {
  const DemoOptions o = short_demo("decal");
  ASSERT_EQ(run_demo(o), 0);
  for (int i = 0; i < o.frames; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "frame_%03d.png", i);
    const cv::Mat frame = cv::imread((fs::path(o.out_dir) / name).string());
    ASSERT_FALSE(frame.empty()) << name;
    EXPECT_EQ(frame.cols, o.width);
    EXPECT_EQ(frame.rows, o.height);
  }
  EXPECT_FALSE(cv::imread((fs::path(o.out_dir) / "contact_sheet.png").string()).empty());

  const nlohmann::json summary = read_summary(o);
  ASSERT_EQ(summary["frames"].size(), static_cast<size_t>(o.frames));
  const int retire_at = 2 * o.frames / 3;
  int frames_with_visible_grasp = 0;
  for (const auto& row : summary["frames"]) {
    const int i = row["frame"];
    // The place anchor lies on the open table top: visible from every orbit position.
    ASSERT_TRUE(row.contains("place")) << "frame " << i;
    EXPECT_GT(row["place"]["pixel_count"].get<int>(), 20) << "frame " << i;
    if (i < retire_at) {
      ASSERT_TRUE(row.contains("grasp")) << "frame " << i;
      if (row["grasp"]["pixel_count"].get<int>() > 5) ++frames_with_visible_grasp;
      EXPECT_EQ(row["stage"], "PRE_GRASP");
    } else {
      EXPECT_FALSE(row.contains("grasp")) << "grasp anchor drawn after retirement, frame " << i;
      EXPECT_EQ(row["stage"], "POST_GRASP");
    }
  }
  // The handle faces the camera for part of the orbit and turns away (occluded) for the rest.
  EXPECT_GE(frames_with_visible_grasp, 2);
}

TEST(Demo, RejectsBadOptionsWithAMessage) {
  DemoOptions o = short_demo("bad");
  o.mode = "sparkles";
  try {
    run_demo(o);
    FAIL() << "expected an error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("--mode"), std::string::npos) << e.what();
  }
  o = short_demo("bad");
  o.frames = 0;
  EXPECT_THROW(run_demo(o), std::invalid_argument);
}
