// `spacevla collect`: the paper's dataset layout from real expert episodes (MuJoCo, anchor server on
// loopback), the split, OpenVLA statistics, write-aside + resume, determinism, bad options.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "spacevla/loop/anchor_marker.hpp"
#include "spacevla/loop/episode_runner.hpp"
#include "collect.hpp"
#include "dataset_stats.hpp"
#include "episode_json.hpp"
#include "spacevla/projection/asset_catalog.hpp"
#include "spacevla/projection/overlay.hpp"
#include "spacevla/sim_backend/simulator.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
namespace ex = spacevla::experiments;

namespace {

ex::CollectOptions small(const std::string& name, int episodes) {
  ex::CollectOptions o;
  o.out_dir = (fs::temp_directory_path() / ("spacevla_collect_test_" + name)).string();
  fs::remove_all(o.out_dir);
  o.assets_dir = SPACEVLA_ASSETS_DIR;
  o.episodes = episodes;
  o.seed = 40;
  o.width = 96;
  o.height = 96;
  o.workers = 2;
  o.progress = false;
  return o;
}

json read_json(const fs::path& p) {
  std::ifstream in(p);
  return json::parse(in);
}

std::vector<json> read_jsonl(const fs::path& p) {
  std::ifstream in(p);
  std::vector<json> rows;
  for (std::string line; std::getline(in, line);) rows.push_back(json::parse(line));
  return rows;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// index -> episode directory
std::map<int, fs::path> episode_dirs(const std::string& out) {
  std::map<int, fs::path> dirs;
  for (const auto& e : fs::directory_iterator(out)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("episode_", 0) == 0) dirs[std::stoi(name.substr(8, 4))] = e.path();
  }
  return dirs;
}

// relative path -> bytes of every regular file under `dir`.
std::map<std::string, std::string> all_files(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = slurp(e.path());
  }
  return files;
}

size_t count_files(const fs::path& dir) {
  return static_cast<size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator{}));
}

}  // namespace

TEST(CollectSplit, TwoHundredEpisodesSplit120To80ByEpisodeDeterministically) {
  const std::vector<int> train = ex::train_episode_indices(200, 0.6, 0);
  ASSERT_EQ(train.size(), 120u);
  EXPECT_TRUE(std::is_sorted(train.begin(), train.end()));
  EXPECT_EQ(std::set<int>(train.begin(), train.end()).size(), 120u);
  EXPECT_GE(train.front(), 0);
  EXPECT_LT(train.back(), 200);
  EXPECT_EQ(train, ex::train_episode_indices(200, 0.6, 0));
  EXPECT_NE(train, ex::train_episode_indices(200, 0.6, 1));
  // Not simply the first 120: the held-out episodes are spread over the collection order.
  EXPECT_GT(train.back(), 150);
  EXPECT_EQ(ex::train_episode_indices(5, 0.6, 0).size(), 3u);
  EXPECT_EQ(ex::episode_prefix(7), "episode_0007");
  EXPECT_NE(ex::episode_seed(0, 1, 0), ex::episode_seed(0, 1, 1));
  EXPECT_NE(ex::episode_seed(0, 1, 1), ex::episode_seed(0, 2, 0));
}

TEST(DatasetStatistics, MatchNumpyConventions) {
  std::vector<ex::ActionRow> rows;
  for (int i = 0; i <= 100; ++i) rows.push_back({double(i), -double(i), 1, 0, 0, 0, i % 2 ? 1.0 : 0.0});
  const ex::ActionStatistics s = ex::compute_action_statistics(rows, 3);
  EXPECT_DOUBLE_EQ(s.mean[0], 50);
  EXPECT_NEAR(s.std[0], std::sqrt(850.0), 1e-12);  // population std of 0..100
  EXPECT_DOUBLE_EQ(s.q01[0], 1.0);                  // numpy.quantile(range(101), 0.01)
  EXPECT_DOUBLE_EQ(s.q99[0], 99.0);
  EXPECT_DOUBLE_EQ(s.min[1], -100);
  EXPECT_DOUBLE_EQ(s.q01[1], -99.0);
  EXPECT_DOUBLE_EQ(s.std[2], 0);
  EXPECT_EQ(s.num_transitions, 101u);
  EXPECT_EQ(s.num_trajectories, 3u);
  const json j = ex::to_json(s, s);
  EXPECT_EQ(j["action"]["mask"], json({true, true, true, true, true, true, false}));
  EXPECT_EQ(j["proprio"]["q99"][0], 99.0);
  EXPECT_FALSE(j["proprio"].contains("mask"));  // OpenVLA's proprio block has none
  // 1 of 101 strictly below q01 and 1 strictly above q99 in dimension 0; none in the constant one.
  const ex::ActionRow outside = ex::fraction_outside_q01_q99(rows, s);
  EXPECT_DOUBLE_EQ(outside[0], 2.0 / 101);
  EXPECT_DOUBLE_EQ(outside[2], 0.0);
  // Proprio orientation: the tool pointing down (tool z = -world z) is roll pi, never -pi.
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix() *
               Eigen::AngleAxisd(-1e-9, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.3, -0.1, 0.2);
  const ex::ProprioRow p = ex::proprio_row(T, 0.4);
  EXPECT_NEAR(p[3], M_PI, 1e-6);
  EXPECT_NEAR(p[0], 0.3, 1e-15);
  EXPECT_EQ(p[6], 0.4);
  EXPECT_DOUBLE_EQ(ex::quantile_sorted({0, 10}, 0.25), 2.5);
  EXPECT_THROW(ex::compute_action_statistics({}, 0), std::invalid_argument);
}

TEST(Collect, WritesThePapersLayoutResumesAndIsDeterministic) {
  ex::CollectOptions o = small("layout", 3);
  const ex::CollectSummary first = ex::run_collect(o);
  EXPECT_EQ(first.collected, 3);
  EXPECT_EQ(first.resumed, 0);
  EXPECT_EQ(first.failed_episodes, 0);
  std::map<int, fs::path> dirs = episode_dirs(o.out_dir);
  ASSERT_EQ(dirs.size(), 3u);
  const std::vector<int> train = ex::train_episode_indices(3, o.train_fraction, o.seed);
  ASSERT_EQ(train.size(), 2u);  // round(3 * 0.6)

  std::vector<ex::ActionRow> train_actions;
  for (const auto& [index, dir] : dirs) {
    SCOPED_TRACE(dir.string());
    const json meta = read_json(dir / "metadata.json");
    EXPECT_EQ(meta["episode"], index);
    EXPECT_TRUE(meta["expert_success"].get<bool>());
    EXPECT_EQ(meta["width"], 96);
    const int frames = meta["frames"];
    const int steps = meta["steps"];
    EXPECT_EQ(frames, steps + 1);
    EXPECT_GT(steps, 30);
    EXPECT_EQ(count_files(dir / "frames" / "raw"), static_cast<size_t>(frames));
    EXPECT_EQ(count_files(dir / "frames" / "marked"), static_cast<size_t>(frames));
    const cv::Mat img = cv::imread((dir / "frames" / "marked" / "0000.png").string());
    EXPECT_EQ(img.cols, 96);
    EXPECT_EQ(img.rows, 96);

    const std::vector<json> trajectory = read_jsonl(dir / "trajectory.jsonl");
    ASSERT_EQ(trajectory.size(), static_cast<size_t>(frames));
    EXPECT_TRUE(trajectory.back()["action"].is_null());
    EXPECT_EQ(trajectory.front()["action"].size(), 7u);
    EXPECT_EQ(trajectory.back()["events"]["place_success"], true);
    const std::vector<json> samples = read_jsonl(dir / "openvla_train.jsonl");
    ASSERT_EQ(samples.size(), static_cast<size_t>(steps));
    EXPECT_EQ(samples[0]["instruction"], std::string(spacevla::loop::kAnchorInstruction));
    EXPECT_EQ(samples[5]["action"], trajectory[5]["action"]);
    EXPECT_TRUE(fs::exists(dir / samples[5]["image"].get<std::string>()));

    // Anchors object-relative as stored; image-space masks per frame: both before the grasp event,
    // only the place mask after it (the grasp anchor retired on the server).
    const json ann = read_json(dir / "annotations.json");
    EXPECT_EQ(ann["grasp_anchor"]["parent_object_id"], "object");
    EXPECT_EQ(ann["place_anchor"]["parent_object_id"], "table");
    // Anchor ids from the dataset's creation time and the episode's seed (the same bytes on a resume).
    const std::string id = "ds" + read_json(fs::path(o.out_dir) / "collect_config.json")["created_utc"].get<std::string>() +
                           "_s" + std::to_string(meta["seed"].get<uint64_t>());
    EXPECT_EQ(ann["grasp_anchor"]["anchor_id"], id + "_grasp");
    EXPECT_EQ(ann["place_anchor"]["anchor_id"], id + "_place");
    EXPECT_EQ(dir.filename().string().substr(13), read_json(fs::path(o.out_dir) / "collect_config.json")["created_utc"]);
    // Every anchor re-derived from the files alone: its parent's saved pose times the stored
    // object-relative pose lands on the anchor's world point (the place anchor on the table; the
    // grasp anchor on the object at its initial pose).
    std::map<std::string, Eigen::Isometry3d> parents;
    for (const json& so : ann["scene_objects"]) {
      parents[so["object_id"].get<std::string>()] = ex::pose_from_json(so["T_world_object"], "scene_objects");
    }
    ASSERT_EQ(parents.size(), 2u);
    EXPECT_EQ(ann["scene_objects"][1]["asset"], meta["object"]);
    for (const char* key : {"place_anchor", "grasp_anchor"}) {
      const json& anchor = ann[key];
      const Eigen::Vector3d p_world = parents.at(anchor["parent_object_id"].get<std::string>()) *
                                      ex::pose_from_json(anchor["T_parent_anchor"], key).translation();
      const Eigen::Vector3d expected(anchor["p_world_initial"][0].get<double>(), anchor["p_world_initial"][1].get<double>(),
                                     anchor["p_world_initial"][2].get<double>());
      EXPECT_LT((p_world - expected).norm(), 1e-9) << key;
    }
    const Eigen::Vector3d place(ann["place_anchor_p_world"][0].get<double>(), ann["place_anchor_p_world"][1].get<double>(),
                                ann["place_anchor_p_world"][2].get<double>());
    EXPECT_LT((parents.at("table") * ex::pose_from_json(ann["place_anchor"]["T_parent_anchor"], "place").translation() -
               place).norm(), 1e-9);
    // The camera model as the masks used it, distortion included (k1 k2 p1 p2 k3, OpenCV's).
    const json& camera = ann["frames"][0]["camera"];
    for (const char* k : {"k1", "k2", "p1", "p2", "k3"}) EXPECT_TRUE(camera["distortion"][k].is_number()) << k;
    EXPECT_EQ(camera["intrinsics"]["width"], 96);
    // Every action was executed as given, and the controller says so.
    EXPECT_TRUE(meta["actions_executed_as_given"].get<bool>());
    EXPECT_EQ(meta["controller"]["reanchored_steps"], 0);
    ASSERT_EQ(ann["frames"].size(), static_cast<size_t>(frames));
    int pre = 0, post = 0, grasp_shown = 0, grasp_visible = 0;
    for (size_t k = 0; k < trajectory.size(); ++k) {
      std::set<std::string> kinds;
      for (const json& m : ann["frames"][k]["masks"]) {
        kinds.insert(m["kind"].get<std::string>());
        // The masks themselves: visible and hidden pixels, each an RLE over its own tight box.
        for (const char* part : {"", "hidden_"}) {
          const json& box = m[std::string(part) + "bbox"];
          const cv::Rect rect(box[0].get<int>(), box[1].get<int>(), box[2].get<int>(), box[3].get<int>());
          const int count = m[std::string(part) + "pixel_count"].get<int>();
          const std::vector<uint32_t> runs = m[std::string(part) + "rle"].get<std::vector<uint32_t>>();
          if (count == 0) {
            EXPECT_TRUE(runs.empty()) << "frame " << k;
            continue;
          }
          EXPECT_TRUE((rect & cv::Rect(0, 0, 96, 96)) == rect) << "frame " << k;
          EXPECT_EQ(cv::countNonZero(spacevla::projection::rle_decode(rect, runs)), count) << "frame " << k;
        }
        if (m["kind"] == "GRASP") {
          grasp_shown += m["pixel_count"].get<int>() + m["hidden_pixel_count"].get<int>() > 0;
          grasp_visible += m["visible_fraction"].get<double>() >= 0.5;
        }
      }
      EXPECT_TRUE(kinds.count("PLACE")) << "frame " << k;
      if (trajectory[k]["stage"] == "PRE_GRASP") {
        ++pre;
        EXPECT_TRUE(kinds.count("GRASP")) << "frame " << k;
      } else {
        ++post;
        EXPECT_FALSE(kinds.count("GRASP")) << "frame " << k;
      }
    }
    EXPECT_GT(pre, 10);
    EXPECT_GT(post, 10);
    // The statistic metadata.json reports: the grasp mark in every pre-grasp frame (ghosted where hidden).
    EXPECT_EQ(meta["grasp_intent"]["pre_grasp_frames"], pre);
    EXPECT_EQ(meta["grasp_intent"]["shown_frames"], grasp_shown);
    EXPECT_EQ(meta["grasp_intent"]["visible_frames"], grasp_visible);
    // At this test's 96x96 a 2 cm mark on a 4 mm rim can fall between pixel centres for a frame or two.
    EXPECT_GE(grasp_shown, 0.9 * pre);
    if (std::binary_search(train.begin(), train.end(), index)) {
      for (const json& s : samples) train_actions.push_back(s["action"].get<ex::ActionRow>());
    }
  }

  // Dataset level: manifest, split files, statistics from the training split only.
  const json manifest = read_json(fs::path(o.out_dir) / "dataset.json");
  EXPECT_EQ(manifest["train_episodes"], 2);
  EXPECT_EQ(manifest["val_episodes"], 1);
  // Per affordance, the grasp intent over the pre-grasp frames: shown in (nearly) every one.
  long intent_frames = 0;
  for (const auto& [affordance, entry] : manifest["per_affordance"].items()) {
    SCOPED_TRACE(affordance);
    ASSERT_TRUE(entry.contains("grasp_intent"));
    EXPECT_GE(entry["grasp_intent"]["shown_fraction"].get<double>(), 0.9);
    EXPECT_GE(entry["grasp_intent"]["visible_fraction"].get<double>(), 0.0);
    EXPECT_LE(entry["grasp_intent"]["visible_fraction"].get<double>(), 1.0);
    intent_frames += entry["grasp_intent"]["pre_grasp_frames"].get<long>();
    ASSERT_TRUE(first.intent.count(affordance));
    EXPECT_EQ(first.intent.at(affordance).pre_grasp_frames, entry["grasp_intent"]["pre_grasp_frames"].get<long>());
  }
  EXPECT_GT(intent_frames, 30);
  const std::vector<json> train_rows = read_jsonl(fs::path(o.out_dir) / "openvla_train.jsonl");
  const std::vector<json> val_rows = read_jsonl(fs::path(o.out_dir) / "openvla_val.jsonl");
  EXPECT_EQ(train_rows.size(), train_actions.size());
  EXPECT_FALSE(val_rows.empty());
  EXPECT_TRUE(fs::exists(fs::path(o.out_dir) / val_rows[0]["image"].get<std::string>()));
  const json stats = read_json(fs::path(o.out_dir) / "dataset_statistics.json");
  const ex::ActionStatistics expected = ex::compute_action_statistics(train_actions, 2);
  const json& a = stats["spacevla_tabletop"]["action"];
  for (int k = 0; k < 7; ++k) {
    EXPECT_DOUBLE_EQ(a["mean"][k].get<double>(), expected.mean[k]);
    EXPECT_DOUBLE_EQ(a["q99"][k].get<double>(), expected.q99[k]);
  }
  EXPECT_EQ(stats["spacevla_tabletop"]["num_transitions"], train_actions.size());
  EXPECT_EQ(stats["spacevla_tabletop"]["num_trajectories"], 2);
  // proprio: the state each training action was taken from, [x y z roll pitch yaw gripper_opening].
  const json& proprio = stats["spacevla_tabletop"]["proprio"];
  ASSERT_EQ(proprio["mean"].size(), 7u);
  for (const char* k : {"std", "min", "max", "q01", "q99"}) EXPECT_EQ(proprio[k].size(), 7u) << k;
  EXPECT_GT(proprio["min"][2].get<double>(), 0.0);              // the tcp stays above the floor
  EXPECT_NEAR(proprio["mean"][3].get<double>(), M_PI, 1.0);      // tool down: roll ~ pi, never wrapped
  EXPECT_GE(proprio["min"][6].get<double>(), 0.0);
  EXPECT_LE(proprio["max"][6].get<double>(), 1.0);
  EXPECT_LT(proprio["min"][6].get<double>(), 0.5);  // closed on the object for part of each episode
  // The labels are the motion, measured from the files: every step's action against the tcp motion
  // that followed it.
  const json& lm = manifest["label_motion"];
  EXPECT_EQ(lm["steps"].get<size_t>(), train_actions.size() + val_rows.size());
  EXPECT_LE(lm["translation_error_m"]["p99"].get<double>(), 1e-3);
  EXPECT_LE(lm["rotation_error_rad"]["p99"].get<double>(), 0.01);
  EXPECT_LE(lm["max_episode_drift_m"].get<double>(), 0.01);
  EXPECT_EQ(lm["episodes_drift_over_1cm"], 0);
  ASSERT_EQ(manifest["action_outside_q01_q99"].size(), 7u);
  EXPECT_EQ(manifest["name"], "spacevla_tabletop");
  // The dataset at a glance: one captioned tile per episode (96 px frames shown at 160 px).
  const cv::Mat preview = cv::imread((fs::path(o.out_dir) / "preview.png").string());
  EXPECT_EQ(preview.cols, 4 + 3 * (160 + 4));
  EXPECT_EQ(preview.rows, 4 + 160 + 4);

  // Interrupt: episode 1 lost, a half-written one left behind. The resume re-records only episode 1,
  // identically (deterministic per seed), and leaves the others alone.
  const std::map<std::string, std::string> before = all_files(o.out_dir);
  fs::remove_all(dirs[1]);
  fs::create_directories(fs::path(o.out_dir) / ".episode_0001.partial" / "frames");
  std::ofstream(fs::path(o.out_dir) / ".episode_0001.partial" / "trajectory.jsonl") << "{\"truncated";
  const ex::CollectSummary second = ex::run_collect(o);
  EXPECT_EQ(second.collected, 1);
  EXPECT_EQ(second.resumed, 2);
  EXPECT_FALSE(fs::exists(fs::path(o.out_dir) / ".episode_0001.partial"));
  const std::map<int, fs::path> after = episode_dirs(o.out_dir);
  ASSERT_EQ(after.size(), 3u);
  EXPECT_EQ(after.at(0), dirs[0]);
  EXPECT_EQ(after.at(2), dirs[2]);
  // Byte for byte the uninterrupted dataset: every file (frames, trajectories, annotations with their
  // anchor ids, metadata, the manifest, split files, statistics, preview) and every name.
  const std::map<std::string, std::string> resumed = all_files(o.out_dir);
  EXPECT_EQ(resumed.size(), before.size());
  for (const auto& [name, bytes] : before) {
    const auto it = resumed.find(name);
    if (it == resumed.end()) {
      ADD_FAILURE() << name << " missing after the resume";
    } else {
      EXPECT_TRUE(it->second == bytes) << name << " differs after the resume";
    }
  }

  // A resume with options that change the data is refused, naming the folder.
  ex::CollectOptions other = o;
  other.seed = 41;
  try {
    ex::run_collect(other);
    FAIL() << "a different seed resumed into the same folder";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("other options"), std::string::npos) << e.what();
  }
}

// The no-anchor baseline under the paper's fixed camera (--no-anchors --camera static): no anchor
// client at all (an empty address used to print gRPC's "target uri is not valid"), unmarked frames,
// its own instruction and its own statistics key, and one camera for every frame of every episode.
TEST(Collect, NoAnchorBaselineUnderTheFixedCamera) {
  ex::CollectOptions o = small("noanchor", 2);
  o.anchors = false;
  o.camera = "static";
  testing::internal::CaptureStderr();
  ex::run_collect(o);
  const std::string stderr_text = testing::internal::GetCapturedStderr();
  EXPECT_EQ(stderr_text.find("target uri"), std::string::npos) << stderr_text;
  const std::map<int, fs::path> dirs = episode_dirs(o.out_dir);
  ASSERT_EQ(dirs.size(), 2u);
  std::set<std::string> cameras;
  for (const auto& [index, dir] : dirs) {
    EXPECT_EQ(slurp(dir / "frames" / "raw" / "0003.png"), slurp(dir / "frames" / "marked" / "0003.png"));
    EXPECT_EQ(read_jsonl(dir / "openvla_train.jsonl")[0]["instruction"], std::string(spacevla::loop::kNoAnchorInstruction));
    const json ann = read_json(dir / "annotations.json");
    EXPECT_TRUE(ann["grasp_anchor"].is_null());
    EXPECT_EQ(read_json(dir / "metadata.json")["camera"], "static");
    for (const json& frame : ann["frames"]) cameras.insert(frame["camera"].dump());
  }
  EXPECT_EQ(cameras.size(), 1u) << "the fixed camera moved";
  const json stats = read_json(fs::path(o.out_dir) / "dataset_statistics.json");
  EXPECT_TRUE(stats.contains("spacevla_tabletop_no_anchors"));
  EXPECT_FALSE(stats.contains("spacevla_tabletop"));  // never mistaken for the anchored dataset's
  const json manifest = read_json(fs::path(o.out_dir) / "dataset.json");
  EXPECT_EQ(manifest["name"], "spacevla_tabletop_no_anchors");
  EXPECT_EQ(manifest["camera_mix"], json({{"static", 2}}));
}

TEST(Collect, BadOptionsAreRejectedNamingTheOption) {
  auto message = [](ex::CollectOptions o) {
    try {
      ex::run_collect(o);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  ex::CollectOptions o = small("bad", 1);
  o.episodes = 0;
  EXPECT_NE(message(o).find("--episodes"), std::string::npos);
  o = small("bad", 1);
  o.width = 4;
  EXPECT_NE(message(o).find("--size"), std::string::npos);
  o = small("bad", 1);
  o.camera = "drone";
  EXPECT_NE(message(o).find("drone"), std::string::npos);
  o = small("bad", 1);
  o.expert_step_m = 0.2;
  EXPECT_NE(message(o).find("--expert-step"), std::string::npos);
  o = small("bad", 1);
  o.train_fraction = 1.5;
  EXPECT_NE(message(o).find("--train-fraction"), std::string::npos);
  o = small("bad", 1);
  o.dart_sigma_m = -0.001;
  EXPECT_NE(message(o).find("--dart-sigma-m"), std::string::npos);
  o = small("bad", 1);
  o.dart_sigma_rad = 0.5;
  EXPECT_NE(message(o).find("--dart-sigma-rad"), std::string::npos);
  o = small("bad", 1);
  o.dart_sigma_m = 0.003;
  o.place_tolerance_m = 0.02;
  EXPECT_NE(message(o).find("--place-tolerance: must be in (0, 0.01]"), std::string::npos) << message(o);
  o = small("bad", 1);
  o.dart_false_close = 1.5;
  EXPECT_NE(message(o).find("--dart-false-close: must be a probability in [0, 1]"), std::string::npos) << message(o);
  o = small("bad", 1);
  o.grasp = "sideways";
  EXPECT_NE(message(o).find("--grasp: 'sideways' is not any, side or top"), std::string::npos) << message(o);
  o = small("bad", 1);
  o.dart_false_close = 0.5;
  o.dart_executable_only = true;  // the false close alone perturbs no motion
  EXPECT_NE(message(o).find("--dart-executable-only: applies to DART's motion noise"), std::string::npos) << message(o);
  o = small("bad", 1);
  o.place_tolerance_m = 0.01;  // without DART: the default expert never re-plans a placement
  EXPECT_NE(message(o).find("--place-tolerance: applies to the re-planning expert of DART"), std::string::npos)
      << message(o);
}

// DART: the executed actions carry the noise, the recorded labels are the expert's clean actions;
// the sigmas are part of the dataset's options (recorded, and a resume must match them).
TEST(Collect, DartNoiseIsExecutedNotRecordedAndPartOfTheOptions) {
  ex::CollectOptions o = small("dart", 1);
  o.anchors = false;
  o.camera = "static";
  o.dart_sigma_m = 0.002;
  o.dart_sigma_rad = 0.01;
  o.max_attempts = 1;
  ex::run_collect(o);
  const json config = read_json(fs::path(o.out_dir) / "collect_config.json");
  EXPECT_EQ(config["dart_sigma_m"], 0.002);
  EXPECT_EQ(config["dart_sigma_rad"], 0.01);
  EXPECT_FALSE(config.contains("place_tolerance_m")) << "the default is not recorded (older datasets resume as they are)";
  EXPECT_FALSE(config.contains("dart_false_close")) << "off is not recorded";
  EXPECT_FALSE(config.contains("grasp")) << "every seed (--grasp any) is not recorded";
  EXPECT_FALSE(config.contains("dart_executable_only")) << "off is not recorded";
  const std::map<int, fs::path> dirs = episode_dirs(o.out_dir);
  ASSERT_EQ(dirs.size(), 1u);
  const std::vector<json> rows = read_jsonl(dirs.begin()->second / "trajectory.jsonl");
  const std::vector<json> train = read_jsonl(dirs.begin()->second / "openvla_train.jsonl");
  ASSERT_GT(rows.size(), 10u);
  size_t acted = 0;
  for (const json& row : rows) {
    ASSERT_TRUE(row.contains("executed_action"));
    if (row["action"].is_null()) {
      EXPECT_TRUE(row["executed_action"].is_null());
      continue;
    }
    const std::vector<double> label = row["action"].get<std::vector<double>>();
    const std::vector<double> executed = row["executed_action"].get<std::vector<double>>();
    ASSERT_EQ(executed.size(), 7u);
    for (int i = 0; i < 6; ++i) EXPECT_NE(executed[i], label[i]) << "step " << row["step"] << " component " << i;
    EXPECT_EQ(executed[6], label[6]);
    ASSERT_LT(acted, train.size());
    EXPECT_EQ(train[acted]["action"], row["action"]) << "the training label is the clean action";
    ++acted;
  }
  EXPECT_EQ(acted, train.size());
  // Resuming with other noise (or none) is refused.
  ex::CollectOptions other = o;
  other.dart_sigma_m = 0;
  other.dart_sigma_rad = 0;
  EXPECT_THROW(ex::run_collect(other), std::runtime_error);
  other = o;
  other.dart_sigma_m = 0.003;
  EXPECT_THROW(ex::run_collect(other), std::runtime_error);
  other = o;
  other.place_tolerance_m = 0.01;
  EXPECT_THROW(ex::run_collect(other), std::runtime_error);
  other = o;
  other.dart_false_close = 0.5;
  EXPECT_THROW(ex::run_collect(other), std::runtime_error);
  other = o;
  other.dart_executable_only = true;
  EXPECT_THROW(ex::run_collect(other), std::runtime_error);
  fs::remove_all(o.out_dir);
}

// --grasp: only the seeds whose episode draws that kind of grasp, in seed order, and a retry on the
// next such seed of its attempt stride; the kind is part of the dataset's options.
TEST(Collect, AGraspFilterRecordsOnlyTheSeedsOfThatKindInOrder) {
  // The expected seeds from the Simulator's own draws and the catalog, independently of collect's scan.
  const spacevla::projection::AssetCatalog catalog(SPACEVLA_ASSETS_DIR);
  auto side = [&](uint64_t seed) {
    spacevla::sim_backend::EpisodeConfig config;
    config.seed = seed;
    spacevla::sim_backend::SimOptions sim;
    sim.assets_dir = SPACEVLA_ASSETS_DIR;
    const spacevla::sim_backend::EpisodeInfo e = spacevla::sim_backend::plan_episode(config, sim);
    return catalog.object(e.object).grasp(e.affordance).from_the_side();
  };
  for (const std::string kind : {"side", "top"}) {
    ex::CollectOptions o = small("grasp_" + kind, 3);
    o.seed = 8480;  // 8480, 8481 and 8483 draw top-down grasps, 8482 a side one: each kind skips some
    o.anchors = false;
    o.camera = "static";
    o.max_steps = 4;      // the layouts are the point: every attempt fails (and is kept, as failed)
    o.max_attempts = 2;   // so each episode's record is its retry's
    o.grasp = kind;
    ex::run_collect(o);
    EXPECT_EQ(read_json(fs::path(o.out_dir) / "collect_config.json")["grasp"], kind);
    std::vector<uint64_t> first;
    for (uint64_t s = o.seed; first.size() < 3; ++s) {
      if (side(s) == (kind == "side")) first.push_back(s);
    }
    EXPECT_GT(first.back(), o.seed + 2) << kind << ": the base seeds must not all be of one kind";
    const std::map<int, fs::path> dirs = episode_dirs(o.out_dir);
    ASSERT_EQ(dirs.size(), 3u) << kind;
    for (const auto& [index, dir] : dirs) {
      const json meta = read_json(dir / "metadata.json");
      uint64_t retry = first[index] + (uint64_t{1} << 32);
      while (side(retry) != (kind == "side")) retry += uint64_t{1} << 32;
      EXPECT_EQ(meta["attempt"], 1) << kind << " episode " << index;
      EXPECT_EQ(meta["seed"].get<uint64_t>(), retry) << kind << " episode " << index;
      EXPECT_EQ(catalog.object(meta["object"]).grasp(meta["affordance"]).from_the_side(), kind == "side")
          << meta["object"] << "/" << meta["affordance"];
    }
    ex::CollectOptions other = o;
    other.grasp = "any";
    EXPECT_THROW(ex::run_collect(other), std::runtime_error) << "a resume must ask for the same kind";
    fs::remove_all(o.out_dir);
  }
}

// DART for the gripper: the false close is executed (executed_action's gripper closed) while the
// recorded and training labels stay the expert's open gripper; recorded in the options.
TEST(Collect, AFalseCloseIsExecutedWhileTheLabelsStayOpen) {
  ex::CollectOptions o = small("false_close", 1);
  o.anchors = false;
  o.camera = "static";
  o.dart_false_close = 1;  // every episode: without Gaussian noise (the expert still re-plans)
  o.max_attempts = 1;
  ex::run_collect(o);
  const json config = read_json(fs::path(o.out_dir) / "collect_config.json");
  EXPECT_EQ(config["dart_false_close"], 1.0);
  EXPECT_EQ(config["dart_sigma_m"], 0.0);
  const std::map<int, fs::path> dirs = episode_dirs(o.out_dir);
  ASSERT_EQ(dirs.size(), 1u);
  int closed_open = 0;
  for (const json& row : read_jsonl(dirs.begin()->second / "trajectory.jsonl")) {
    if (row["action"].is_null()) continue;
    const std::vector<double> label = row["action"].get<std::vector<double>>();
    const std::vector<double> executed = row["executed_action"].get<std::vector<double>>();
    for (int i = 0; i < 6; ++i) EXPECT_EQ(executed[i], label[i]) << "no Gaussian noise asked for";
    if (executed[6] == 0.0 && label[6] == 1.0) ++closed_open;
    else EXPECT_EQ(executed[6], label[6]) << "step " << row["step"];
  }
  EXPECT_EQ(closed_open, spacevla::loop::ExecutionNoise{}.false_close_steps);
  fs::remove_all(o.out_dir);
}
