// The main job, run as CI runs it: one MuJoCo pick-and-place with anchor masks under an orbiting camera.
// A broken demo (expert failing, masks missing, outputs unreadable) fails here.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "demo.hpp"

namespace fs = std::filesystem;
using spacevla::experiments::DemoOptions;
using spacevla::experiments::kDemoExitTaskFailed;
using spacevla::experiments::kRayAuthoringToleranceM;
using spacevla::experiments::run_demo;

namespace {

DemoOptions small_demo(const std::string& name) {
  DemoOptions o;
  o.out_dir = (fs::temp_directory_path() / ("spacevla_demo_test_" + name)).string();
  fs::remove_all(o.out_dir);
  o.assets_dir = SPACEVLA_ASSETS_DIR;
  o.width = 160;
  o.height = 120;
  o.quiet = true;
  return o;
}

nlohmann::json read_summary(const DemoOptions& o) {
  std::ifstream in(fs::path(o.out_dir) / "summary.json");
  return nlohmann::json::parse(in);
}

int count_frame_pngs(const DemoOptions& o) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(o.out_dir)) n += e.path().filename().string().rfind("frame_", 0) == 0;
  return n;
}

}  // namespace

TEST(Demo, ExpertEpisodeWithReprojectedMasksVideoAndContactSheet) {
  const DemoOptions o = small_demo("episode");
  ASSERT_EQ(run_demo(o), 0);
  const nlohmann::json s = read_summary(o);

  // The default episode, completed by the task rules.
  EXPECT_EQ(s["episode"]["object"], "mug");
  EXPECT_EQ(s["episode"]["affordance"], "handle");
  EXPECT_EQ(s["episode"]["camera"], "orbit");
  const auto& outcome = s["outcome"];
  ASSERT_TRUE(outcome["success"].get<bool>()) << outcome.dump(2);
  EXPECT_TRUE(outcome["events"]["grasp_success"].get<bool>());
  EXPECT_TRUE(outcome["events"]["place_success"].get<bool>());
  EXPECT_FALSE(outcome["events"]["dropped"].get<bool>());
  EXPECT_EQ(outcome["last_expert_phase"], "done");
  const double grasp_d = outcome["events"]["grasp_distance_m"], place_d = outcome["events"]["place_distance_m"];
  EXPECT_GE(grasp_d, 0.0);
  EXPECT_LT(grasp_d, s["anchors"]["grasp"]["radius_m"].get<double>());
  EXPECT_GE(place_d, 0.0);
  EXPECT_LT(place_d, s["anchors"]["place"]["radius_m"].get<double>());
  const int steps = outcome["steps"];
  EXPECT_GT(steps, 30);
  EXPECT_LT(steps, o.max_steps);

  // Ray-cast authoring lands on the episode's anchors, on the same parents.
  for (const char* kind : {"grasp", "place"}) {
    const auto& a = s["anchors"][kind];
    EXPECT_LT(a["ray_authoring_deviation_m"].get<double>(), kRayAuthoringToleranceM) << kind;
    EXPECT_EQ(a["ray_authored_parent_object_id"], a["parent_object_id"]) << kind;
  }
  EXPECT_EQ(s["anchors"]["grasp"]["parent_object_id"], "object");
  EXPECT_EQ(s["anchors"]["place"]["parent_object_id"], "table");
  // The authoring went through the XR client on the simulated headset: its trace is beside the outputs.
  EXPECT_TRUE(fs::exists(fs::path(o.out_dir) / "headset_trace.txt"));
  // ... in an OpenGL session: what the headset showed at the two selects (left eye | right eye, 480 px
  // each), the grasp anchor's green in the first, the place anchor's blue added in the second.
  ASSERT_EQ(s["files"]["headset_views"].size(), 2u) << s["files"].dump();
  int green_px[2] = {0, 0}, blue_px[2] = {0, 0};
  for (int i = 0; i < 2; ++i) {
    const cv::Mat view = cv::imread((fs::path(o.out_dir) / s["files"]["headset_views"][i].get<std::string>()).string());
    ASSERT_EQ(view.cols, 960);
    ASSERT_EQ(view.rows, 480);
    for (auto it = view.begin<cv::Vec3b>(); it != view.end<cv::Vec3b>(); ++it) {
      const cv::Vec3b& bgr = *it;
      green_px[i] += bgr[1] > 150 && bgr[1] > bgr[0] + 80 && bgr[1] > bgr[2] + 80;
      blue_px[i] += bgr[0] > 150 && bgr[0] > bgr[1] + 80 && bgr[0] > bgr[2] + 80;
    }
  }
  EXPECT_EQ(s["files"]["headset_views"][0], "headset_grasp_select.png");
  EXPECT_GT(green_px[0], 20);
  EXPECT_EQ(blue_px[0], 0);
  EXPECT_GT(green_px[1], 20);
  EXPECT_GT(blue_px[1], 20);

  // One marked frame per observation (reset + every step), as PNGs of the requested size.
  const int frames = steps + 1;
  ASSERT_EQ(s["frames"].size(), static_cast<size_t>(frames));
  EXPECT_EQ(count_frame_pngs(o), frames);
  const cv::Mat first_png = cv::imread((fs::path(o.out_dir) / "frame_000.png").string());
  ASSERT_FALSE(first_png.empty());
  EXPECT_EQ(first_png.cols, o.width);
  EXPECT_EQ(first_png.rows, o.height);
  char last_name[32];
  std::snprintf(last_name, sizeof last_name, "frame_%03d.png", steps);
  EXPECT_TRUE(fs::exists(fs::path(o.out_dir) / last_name));

  // Masks: the grasp anchor drawn (and mostly visible: the handle faces the orbit) until the grasp is
  // done, then retired; the place anchor drawn in every frame, visible at the start.
  const int first_post = outcome["first_post_grasp_step"];
  ASSERT_GT(first_post, 0);
  ASSERT_LT(first_post, frames);
  int visible_grasp = 0;
  for (const auto& row : s["frames"]) {
    const int k = row["step"];
    ASSERT_TRUE(row.contains("place")) << "step " << k;
    if (k < first_post) {
      EXPECT_EQ(row["stage"], "PRE_GRASP") << "step " << k;
      ASSERT_TRUE(row.contains("grasp")) << "step " << k;
      visible_grasp += row["grasp"]["pixel_count"].get<int>() > 5;
    } else {
      EXPECT_EQ(row["stage"], "POST_GRASP") << "step " << k;
      EXPECT_FALSE(row.contains("grasp")) << "grasp anchor drawn after its retirement, step " << k;
    }
  }
  EXPECT_GE(visible_grasp, first_post * 3 / 4) << "of " << first_post << " pre-grasp frames";
  EXPECT_GT(s["frames"][0]["place"]["pixel_count"].get<int>(), 20);
  EXPECT_GT(s["frames"][0]["grasp"]["pixel_count"].get<int>(), 5);
  EXPECT_GT(s["timing"]["mean_render_masks_ms"].get<double>(), 0.0);

  // The video: MJPG AVI, every marked frame, readable back, matching the PNGs.
  const std::string video_path = (fs::path(o.out_dir) / "demo.avi").string();
  ASSERT_TRUE(fs::exists(video_path));
  cv::VideoCapture video(video_path);
  ASSERT_TRUE(video.isOpened()) << video_path;
  EXPECT_EQ(static_cast<int>(video.get(cv::CAP_PROP_FRAME_COUNT)), frames);
  EXPECT_NEAR(video.get(cv::CAP_PROP_FPS), 10.0, 1e-6);
  int read = 0;
  cv::Mat bgr;
  while (video.read(bgr)) {
    ASSERT_EQ(bgr.cols, o.width);
    ASSERT_EQ(bgr.rows, o.height);
    if (read == 0) {
      // Same picture and channel order as frame_000.png (imread gives BGR), up to JPEG loss.
      cv::Mat diff;
      cv::absdiff(bgr, first_png, diff);
      EXPECT_LT(cv::mean(diff)[0] + cv::mean(diff)[1] + cv::mean(diff)[2], 3 * 8.0);
    }
    ++read;
  }
  EXPECT_EQ(read, frames);
  EXPECT_EQ(s["files"]["video_frames"].get<int>(), frames);

  // The contact sheet: 12 captioned tiles (320 px wide + a 22 px caption), 4 columns, a title bar.
  const cv::Mat sheet = cv::imread((fs::path(o.out_dir) / "contact_sheet.png").string());
  ASSERT_FALSE(sheet.empty());
  EXPECT_EQ(s["files"]["contact_sheet_tiles"].get<int>(), o.tiles);
  const int tile_h = 320 * o.height / o.width + 22;
  EXPECT_EQ(sheet.cols, 4 + 4 * (320 + 4));
  EXPECT_EQ(sheet.rows, 30 + 4 + 3 * (tile_h + 4));
}

TEST(Demo, FailsWhenTheExpertDoesNotCompleteTheTask) {
  DemoOptions o = small_demo("failed");
  o.max_steps = 8;  // far too few to grasp
  EXPECT_EQ(run_demo(o), kDemoExitTaskFailed);
  const nlohmann::json s = read_summary(o);  // outputs still written, for the post-mortem
  EXPECT_FALSE(s["outcome"]["success"].get<bool>());
  EXPECT_EQ(s["outcome"]["steps"], 8);
  EXPECT_EQ(count_frame_pngs(o), 9);
}

TEST(Demo, RejectsBadOptionsWithAMessage) {
  DemoOptions o = small_demo("bad");
  o.mode = "sparkles";
  try {
    run_demo(o);
    FAIL() << "expected an error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("--mode"), std::string::npos) << e.what();
  }
  o = small_demo("bad");
  o.max_steps = 0;
  EXPECT_THROW(run_demo(o), std::invalid_argument);
  o = small_demo("bad");
  o.camera = "drone";
  EXPECT_THROW(run_demo(o), std::invalid_argument);
  o = small_demo("bad");
  o.object = "teapot";
  EXPECT_THROW(run_demo(o), std::invalid_argument);  // the simulator names the known objects
}
