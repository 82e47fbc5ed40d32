// spacevla train end to end on a tiny real dataset (4 expert episodes at 64x64 from collect): it
// trains, validates, writes the checkpoints, training.json and the loss curve, the best checkpoint
// loads as a policy and acts in closed loop; a broken dataset is refused naming the file, with
// nothing written. Closed-loop runs (run_closed_loop, collect_dagger) with the hold policy: the step
// budget is the task's time limit, the expert labels at the demonstrations' step, the per-step trace.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <map>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "closed_loop.hpp"
#include "collect.hpp"
#include "spacevla/policy/hold_policy.hpp"
#include "spacevla/tinyvla/dataset.hpp"
#include "spacevla/tinyvla/tinyvla_policy.hpp"
#include "train.hpp"

namespace fs = std::filesystem;
namespace ex = spacevla::experiments;

namespace {

// A closed loop of `seeds` at 64x64, `max_steps` steps each.
ex::ClosedLoopOptions small_loop(std::vector<uint64_t> seeds, int max_steps) {
  ex::ClosedLoopOptions c;
  c.seeds = std::move(seeds);
  c.width = 64;
  c.height = 64;
  c.max_steps = max_steps;
  c.assets_dir = SPACEVLA_ASSETS_DIR;
  return c;
}

const fs::path& tiny_dataset() {
  static const fs::path dir = [] {
    ex::CollectOptions o;
    o.out_dir = (fs::temp_directory_path() / ("spacevla_train_test_data_" + std::to_string(::getpid()))).string();
    o.assets_dir = SPACEVLA_ASSETS_DIR;
    o.episodes = 4;
    o.train_fraction = 0.5;
    o.width = 64;
    o.height = 64;
    o.camera = "static";
    o.depth = true;  // for the depth network's test; the others leave it unread
    o.progress = false;
    fs::remove_all(o.out_dir);
    ex::run_collect(o);
    static const std::string to_remove = o.out_dir;
    std::atexit([] { fs::remove_all(to_remove); });
    return fs::path(o.out_dir);
  }();
  return dir;
}

ex::TrainCommandOptions small_train(const std::string& out) {
  ex::TrainCommandOptions t;
  t.data_dir = tiny_dataset().string();
  t.out_dir = (fs::temp_directory_path() / ("spacevla_train_test_" + out + "_" + std::to_string(::getpid()))).string();
  t.model.image_size = 32;
  t.model.keypoints = 8;
  t.model.chunk = 4;
  t.model.hidden = 64;
  t.train.epochs = 3;
  t.train.batch = 32;
  t.quiet = true;
  t.assets_dir = SPACEVLA_ASSETS_DIR;
  fs::remove_all(t.out_dir);
  return t;
}

// One epoch from the checkpoint of a plain network trained one epoch (`plain`, removed by the
// caller): what a grown network (depth, fovea) starts from.
ex::TrainCommandOptions one_epoch_grown(const std::string& name, ex::TrainCommandOptions* plain) {
  *plain = small_train("plain_" + name);
  plain->train.epochs = 1;
  EXPECT_EQ(ex::run_train(*plain), 0);
  ex::TrainCommandOptions t = small_train(name);
  t.train.epochs = 1;
  t.init_dir = (fs::path(plain->out_dir) / "best").string();
  return t;
}

// One DAgger round of one 10-step episode and one epoch.
void add_one_dagger_round(ex::TrainCommandOptions* t) {
  t->dagger_rounds = 1;
  t->dagger_episodes = 1;
  t->dagger_epochs = 1;
  t->dagger_max_steps = 10;
}

// The checkpoint acts in closed loop on the frames the simulator renders for 10 steps (seed 7).
void expect_ten_closed_loop_steps(const fs::path& checkpoint_dir) {
  const auto s = ex::run_closed_loop(
      [&] { return std::make_unique<spacevla::tinyvla::TinyVlaPolicy>(checkpoint_dir.string()); }, small_loop({7}, 10));
  ASSERT_EQ(s.episodes.size(), 1u);
  EXPECT_EQ(s.episodes[0].end_reason, "time_limit") << s.episodes[0].message;
  EXPECT_EQ(s.episodes[0].steps, 10);
}

}  // namespace

TEST(Train, TrainsValidatesAndWritesACheckpointThatActs) {
  ex::TrainCommandOptions t = small_train("ok");
  t.eval_episodes = 1;
  ASSERT_EQ(ex::run_train(t), 0);
  const fs::path out(t.out_dir);
  for (const char* f : {"best/tinyvla.json", "best/weights.pt", "last/weights.pt", "training.json", "loss_curve.png"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  std::ifstream in(out / "training.json");
  const nlohmann::json log = nlohmann::json::parse(in);
  ASSERT_EQ(log["epochs"].size(), 3u);
  const auto& first = log["epochs"][0];
  const auto& last = log["epochs"][2];
  // It learns: the training loss falls (3 epochs over ~280 frames, same seed every run).
  EXPECT_LT(last["train_loss"].get<double>(), first["train_loss"].get<double>());
  for (const auto& e : log["epochs"]) {
    EXPECT_GT(e["val_loss"].get<double>(), 0);
    EXPECT_GE(e["grasp_error_cm"].get<double>(), 0);
    EXPECT_GT(e["samples_per_s"].get<double>(), 0);
    // collect's annotations and trajectory reached the keypoint loss: the val frames have targets for
    // the grasp mark, the place mark and the TCP (-1 would mean none was read).
    EXPECT_GE(e["grasp_mark_error_px"].get<double>(), 0);
    EXPECT_GE(e["place_mark_error_px"].get<double>(), 0);
    EXPECT_GE(e["tcp_keypoint_error_px"].get<double>(), 0);
  }
  // The closed-loop check ran on the last epoch, on the val split's episode.
  ASSERT_EQ(log["closed_loop"].size(), 1u);
  EXPECT_EQ(log["closed_loop"][0]["episodes"].get<int>(), 1);
  EXPECT_TRUE(last.contains("closed_loop_success"));

  // The best checkpoint serves as a policy: valid actions in closed loop (whatever it achieves).
  spacevla::tinyvla::TinyVlaPolicy policy((out / "best").string());
  EXPECT_EQ(policy.unnorm_keys(), std::vector<std::string>{"spacevla_tabletop"});
  const ex::ClosedLoopOptions c = small_loop({7}, 20);
  const auto s = ex::run_closed_loop(
      [&] { return std::make_unique<spacevla::tinyvla::TinyVlaPolicy>((out / "best").string()); }, c);
  ASSERT_EQ(s.episodes.size(), 1u);
  // The step budget is the task's time limit (20 steps = 2 s of simulated time).
  EXPECT_EQ(s.episodes[0].end_reason, "time_limit") << s.episodes[0].message;
  EXPECT_EQ(s.episodes[0].steps, 20);
  fs::remove_all(out);
}

// A closed loop asked for more than the task monitor's default 30 s (300 steps) gets them: the
// episode is timed out at the step budget, not at the default.
TEST(ClosedLoop, TheStepBudgetIsTheTasksTimeLimit) {
  const ex::ClosedLoopOptions c = small_loop({7}, 310);
  const auto s = ex::run_closed_loop([] { return std::make_unique<spacevla::policy::HoldPolicy>(); }, c);
  ASSERT_EQ(s.episodes.size(), 1u);
  EXPECT_EQ(s.episodes[0].steps, 310) << s.episodes[0].message;
  EXPECT_EQ(s.episodes[0].end_reason, "time_limit");
  EXPECT_FALSE(s.episodes[0].grasp_success);
}

// The expert labels (DAgger) at the demonstrations' step, not at its own 4 cm default, which BOUNDS_Q99
// normalisation would clip (direction distorted) to the data's 7 mm.
TEST(ClosedLoop, DaggerLabelsAtTheDemonstrationsStep) {
  ex::DaggerOptions d;
  d.rollout = small_loop({7}, 12);
  d.image_size = 64;
  const auto frames = ex::collect_dagger([] { return std::make_unique<spacevla::policy::HoldPolicy>(); }, d, "t", nullptr);
  ASSERT_EQ(frames.size(), 1u);
  ASSERT_EQ(frames[0].labels.size(), 12u);
  double largest_m = 0;
  for (const auto& a : frames[0].labels)
    for (int i = 0; i < 3; ++i) largest_m = std::max(largest_m, std::abs(a[i]));
  EXPECT_LE(largest_m, ex::kDemonstrationStepM + 1e-9);
  EXPECT_GT(largest_m, 0.9 * ex::kDemonstrationStepM);  // the transit goes at full demonstration speed
}

// train's closed loop and DAgger take their settings from the dataset's manifest: its val seeds, its
// marks, and the expert that recorded it, so the labeller ends a carry where the demonstrations did
// (collect --place-tolerance) and moves at their step.
TEST(ClosedLoop, DaggerLabelsWithTheDatasetsExpert) {
  const nlohmann::json manifest = {
      {"config", {{"anchors", false}, {"expert_step_m", 0.005}, {"place_tolerance_m", 0.01}}},
      {"episodes",
       {{{"seed", 11}, {"split", "train"}}, {{"seed", 12}, {"split", "val"}}, {{"seed", 13}, {"split", "val"}},
        {{"seed", 14}, {"split", "val"}}}}};
  const ex::DatasetLoopSettings s = ex::loop_settings_from_manifest(manifest, 2);
  EXPECT_EQ(s.val_seeds, (std::vector<uint64_t>{12, 13}));
  EXPECT_FALSE(s.anchors);
  ex::ClosedLoopOptions c;
  c.labeller_step_m = s.labeller_step_m;
  c.labeller_place_tolerance_m = s.labeller_place_tolerance_m;
  const auto labeller = ex::labelling_expert(c);
  EXPECT_DOUBLE_EQ(labeller.max_step_m, 0.005);
  EXPECT_DOUBLE_EQ(labeller.place_align_tol_m, 0.01);
  EXPECT_TRUE(labeller.plan_from_measured);

  // A dataset collected at the expert's defaults records neither: the labeller keeps them.
  const ex::DatasetLoopSettings plain = ex::loop_settings_from_manifest({{"config", {{"anchors", true}}}}, 20);
  EXPECT_TRUE(plain.val_seeds.empty());
  EXPECT_TRUE(plain.anchors);
  EXPECT_DOUBLE_EQ(plain.labeller_step_m, ex::kDemonstrationStepM);
  EXPECT_DOUBLE_EQ(plain.labeller_place_tolerance_m, spacevla::sim_backend::ExpertConfig{}.place_align_tol_m);
}

// rollout --trace: one line per executed step, with what the expert would have done there.
TEST(ClosedLoop, TraceHasOneLinePerStepWithTheExpertsLabel) {
  const fs::path trace = fs::temp_directory_path() / ("spacevla_trace_test_" + std::to_string(::getpid()) + ".jsonl");
  ex::ClosedLoopOptions c = small_loop({7, 8}, 10);
  c.workers = 2;
  c.trace_path = trace.string();
  const auto s = ex::run_closed_loop([] { return std::make_unique<spacevla::policy::HoldPolicy>(); }, c);
  ASSERT_EQ(s.episodes.size(), 2u);
  std::ifstream in(trace);
  std::map<uint64_t, int> lines_per_seed;
  std::map<uint64_t, std::vector<double>> to_place_at_start;
  std::string line;
  while (std::getline(in, line)) {
    const nlohmann::json j = nlohmann::json::parse(line);
    const auto seed = j.at("seed").get<uint64_t>();
    ++lines_per_seed[seed];
    EXPECT_EQ(j.at("stage").get<std::string>(), "PRE_GRASP");
    EXPECT_EQ(j.at("tcp_minus_grasp_m").size(), 3u);
    EXPECT_EQ(j.at("tcp_m").size(), 3u);
    // Nothing touches the object: it stays where it stood, at least 15 cm (plan_episode's rule)
    // from the place anchor, its base on the table (the anchor's height).
    const auto to_place = j.at("object_minus_place_m").get<std::vector<double>>();
    ASSERT_EQ(to_place.size(), 3u);
    EXPECT_GE(std::hypot(to_place[0], to_place[1]), 0.15);
    EXPECT_NEAR(to_place[2], 0.0, 0.01);
    auto& first = to_place_at_start[seed];
    if (first.empty()) first = to_place;
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(to_place[k], first[k], 1e-3);
    // The hold policy holds still; the expert would move (towards the object) at the demonstrations' step.
    const auto executed = j.at("executed").get<std::vector<double>>();
    const auto expert = j.at("expert").get<std::vector<double>>();
    ASSERT_EQ(executed.size(), 7u);
    ASSERT_EQ(expert.size(), 7u);
    EXPECT_EQ(executed[0], 0.0);
    EXPECT_GT(std::abs(expert[0]) + std::abs(expert[1]) + std::abs(expert[2]), 0.001);
    EXPECT_FALSE(j.at("expert_phase").get<std::string>().empty());
  }
  EXPECT_EQ(lines_per_seed, (std::map<uint64_t, int>{{7, 10}, {8, 10}}));
  fs::remove(trace);
}

TEST(Train, DaggerRoundAddsExpertLabelledFrames) {
  ex::TrainCommandOptions t = small_train("dagger");
  t.train.epochs = 1;
  t.dagger_rounds = 1;
  t.dagger_episodes = 2;
  t.dagger_epochs = 1;
  t.dagger_max_steps = 15;
  ASSERT_EQ(ex::run_train(t), 0);
  std::ifstream in(fs::path(t.out_dir) / "training.json");
  const nlohmann::json log = nlohmann::json::parse(in);
  ASSERT_EQ(log["dagger"].size(), 1u);
  EXPECT_EQ(log["dagger"][0]["frames_added"].get<int>(), 2 * 15);
  const auto& epochs = log["epochs"];
  ASSERT_EQ(epochs.size(), 2u);
  EXPECT_EQ(epochs[1]["round"].get<int>(), 1);
  EXPECT_EQ(epochs[1]["train_frames"].get<std::size_t>(), epochs[0]["train_frames"].get<std::size_t>() + 30);
  fs::remove_all(t.out_dir);
}

// collect --depth -> train --depth --init (a network without depth grows) -> a policy that is sent the
// rendered depth in closed loop (PolicySource asks wants_depth()); a dataset without a depth frame is
// named.
TEST(Train, WithDepthGrowsFromACheckpointAndActsOnTheRenderedDepth) {
  ex::TrainCommandOptions plain;
  ex::TrainCommandOptions t = one_epoch_grown("depth", &plain);
  t.model.use_depth = true;
  ASSERT_EQ(ex::run_train(t), 0);
  const auto ck = spacevla::tinyvla::load_checkpoint((fs::path(t.out_dir) / "best").string());
  EXPECT_TRUE(ck.config.use_depth);
  // collect's camera: fovy 45 degrees, square pixels.
  EXPECT_NEAR(ck.config.tan_half_fov_y, std::tan(22.5 * M_PI / 180.0), 1e-3);
  EXPECT_NEAR(ck.config.tan_half_fov_x, ck.config.tan_half_fov_y, 1e-3);
  const auto s = ex::run_closed_loop(
      [&] { return std::make_unique<spacevla::tinyvla::TinyVlaPolicy>((fs::path(t.out_dir) / "best").string()); },
      small_loop({7}, 10));
  ASSERT_EQ(s.episodes.size(), 1u);
  EXPECT_EQ(s.episodes[0].end_reason, "time_limit") << s.episodes[0].message;
  EXPECT_EQ(s.episodes[0].steps, 10);

  const fs::path broken = fs::temp_directory_path() / ("spacevla_train_test_nodepth_" + std::to_string(::getpid()));
  fs::remove_all(broken);
  fs::copy(tiny_dataset(), broken, fs::copy_options::recursive);
  for (const auto& e : fs::directory_iterator(broken))
    if (e.path().filename().string().rfind("episode_0002", 0) == 0) fs::remove(e.path() / "frames" / "depth" / "0005.png");
  fs::remove_all(t.out_dir);
  t.data_dir = broken.string();
  testing::internal::CaptureStderr();
  EXPECT_EQ(ex::run_train(t), 2);
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("depth/0005.png"), std::string::npos) << err;
  EXPECT_NE(err.find("collect --depth"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(t.out_dir));
  fs::remove_all(broken);
  fs::remove_all(plain.out_dir);
}

// train --fovea --init (a network without a fovea grows into one with it): the checkpoint records
// the recording camera, the window's grasp-keypoint error is recorded every epoch, the policy
// acts in closed loop on the frames the simulator renders, and a DAgger round cuts its windows too.
TEST(Train, WithAFoveaGrowsFromACheckpointActsAndRunsDagger) {
  ex::TrainCommandOptions plain;
  ex::TrainCommandOptions t = one_epoch_grown("fovea", &plain);
  t.model.fovea_size = 16;
  add_one_dagger_round(&t);
  ASSERT_EQ(ex::run_train(t), 0);
  const auto ck = spacevla::tinyvla::load_checkpoint((fs::path(t.out_dir) / "best").string());
  EXPECT_EQ(ck.config.fovea_size, 16);
  EXPECT_EQ(ck.config.fovea_camera.intrinsics.width, 64);  // collect's frames
  EXPECT_EQ(ck.config.fovea_camera.intrinsics.height, 64);
  std::ifstream in(fs::path(t.out_dir) / "training.json");
  const nlohmann::json log = nlohmann::json::parse(in);
  ASSERT_EQ(log["epochs"].size(), 2u);
  for (const auto& e : log["epochs"]) EXPECT_GE(e["fovea_grasp_mark_error_px"].get<double>(), 0) << e.dump();
  EXPECT_EQ(log["dagger"][0]["frames_added"].get<int>(), 10);
  expect_ten_closed_loop_steps(fs::path(t.out_dir) / "best");
  // Frames of another size than the recording camera's: the episode ends on the policy's error.
  ex::ClosedLoopOptions other = small_loop({7}, 10);
  other.width = other.height = 48;
  const auto bad = ex::run_closed_loop(
      [&] { return std::make_unique<spacevla::tinyvla::TinyVlaPolicy>((fs::path(t.out_dir) / "best").string()); }, other);
  ASSERT_EQ(bad.episodes.size(), 1u);
  EXPECT_NE(bad.episodes[0].message.find("image: 48x48"), std::string::npos) << bad.episodes[0].message;
  fs::remove_all(t.out_dir);
  fs::remove_all(plain.out_dir);
}

// train --fovea --mark-window: the loader finds the grasp mark from the collected frames' green pixels
// wherever the frame draws two or more of its pixels, within a pixel or two of the annotated centre, and
// nowhere else; the checkpoint records the window; a DAgger round cuts its windows too and the policy
// acts in closed loop. Without --fovea the option is refused before anything is written.
TEST(Train, WithAMarkWindowFindsTheGraspMarkInTheCollectedFramesAndRunsDagger) {
  ex::TrainCommandOptions t = small_train("mark_window");
  t.model.fovea_size = 16;
  t.model.mark_window_size = 16;
  t.train.epochs = 1;
  add_one_dagger_round(&t);
  ASSERT_EQ(ex::run_train(t), 0);
  const auto ck = spacevla::tinyvla::load_checkpoint((fs::path(t.out_dir) / "best").string());
  EXPECT_EQ(ck.config.mark_window_size, 16);
  std::ifstream in(fs::path(t.out_dir) / "training.json");
  const nlohmann::json log = nlohmann::json::parse(in);
  // What the frames could show, from annotations.json: a mark missed can only be a lone visible pixel
  // (below kGraspMarkMinPixels); one found without a visible pixel only the ghost of a hidden mark.
  long lone_pixel = 0, hidden_only = 0;
  for (const auto& entry : fs::directory_iterator(tiny_dataset())) {
    if (!fs::exists(entry.path() / "annotations.json")) continue;
    std::ifstream a(entry.path() / "annotations.json");
    const nlohmann::json annotations = nlohmann::json::parse(a);
    for (const auto& f : annotations.at("frames"))
      for (const auto& m : f["masks"]) {
        if (m["kind"] != "GRASP") continue;
        lone_pixel += m["pixel_count"] == 1 && m["hidden_pixel_count"] == 0;
        hidden_only += m["pixel_count"] == 0 && m["hidden_pixel_count"].get<int>() > 0;
      }
  }
  const auto& c = log.at("mark_window_check");
  EXPECT_GT(c["frames_found_and_annotated"].get<long>(), 100) << c.dump();
  EXPECT_LE(c["frames_annotated_only"].get<long>(), lone_pixel) << c.dump();
  EXPECT_LE(c["frames_found_only"].get<long>(), hidden_only) << c.dump();
  EXPECT_LT(c["mean_offset_px"].get<double>(), 1.0) << c.dump();  // 64² frames: the marks are small
  EXPECT_LT(c["max_offset_px"].get<double>(), 2.0) << c.dump();
  EXPECT_EQ(log["dagger"][0]["frames_added"].get<int>(), 10);
  expect_ten_closed_loop_steps(fs::path(t.out_dir) / "best");
  fs::remove_all(t.out_dir);

  ex::TrainCommandOptions no_fovea = small_train("mark_window_no_fovea");
  no_fovea.model.mark_window_size = 16;
  EXPECT_EQ(ex::run_train(no_fovea), 2);
  EXPECT_FALSE(fs::exists(no_fovea.out_dir));
}

// collect lists an episode whose every attempt failed as "excluded": neither trained on nor validated
// on (the loader once read it as a val episode, so failed demonstrations entered the val figures).
TEST(Train, ExcludedEpisodesAreNeitherTrainNorValAndAnUnknownSplitIsNamed) {
  const fs::path copy = fs::temp_directory_path() / ("spacevla_train_test_excluded_" + std::to_string(::getpid()));
  fs::remove_all(copy);
  fs::copy(tiny_dataset(), copy, fs::copy_options::recursive);
  nlohmann::json manifest;
  std::ifstream(copy / "dataset.json") >> manifest;
  ASSERT_EQ(manifest["episodes"].size(), 4u);
  const auto full = spacevla::tinyvla::load_dataset(copy.string(), 32, 1);
  ASSERT_EQ(full.episodes.size(), 4u);
  const std::size_t val_frames = full.frames(false);
  int excluded = -1;  // the first val episode, excluded and its folder removed: it must not be read
  for (std::size_t i = 0; i < manifest["episodes"].size() && excluded < 0; ++i)
    if (manifest["episodes"][i]["split"] == "val") excluded = static_cast<int>(i);
  ASSERT_GE(excluded, 0);
  manifest["episodes"][excluded]["split"] = "excluded";
  fs::remove_all(copy / manifest["episodes"][excluded]["directory"].get<std::string>());
  std::ofstream(copy / "dataset.json") << manifest.dump();
  const auto kept = spacevla::tinyvla::load_dataset(copy.string(), 32, 1);
  EXPECT_EQ(kept.episodes.size(), 3u);
  EXPECT_EQ(kept.frames(true), full.frames(true));
  EXPECT_LT(kept.frames(false), val_frames);
  EXPECT_GT(kept.frames(false), 0u);
  manifest["episodes"][0]["split"] = "test";
  std::ofstream(copy / "dataset.json") << manifest.dump();
  try {
    (void)spacevla::tinyvla::load_dataset(copy.string(), 32, 1);
    ADD_FAILURE() << "an unknown split was accepted";
  } catch (const spacevla::tinyvla::DatasetError& e) {
    EXPECT_NE(std::string(e.what()).find("episodes[0].split: \"test\""), std::string::npos) << e.what();
  }
  fs::remove_all(copy);
}

// bench/union_datasets.py: the union of one dataset is that dataset to train (the same frames in
// each split through its links) with collect's statistics recomputed to the last bits; a dataset
// given twice is refused and nothing is written.
TEST(Train, UnionOfDatasetsHasCollectsStatisticsAndIsRefusedTwice) {
  const std::string pid = std::to_string(::getpid());
  const fs::path out = fs::temp_directory_path() / ("spacevla_train_test_union_" + pid);
  const fs::path twice = fs::temp_directory_path() / ("spacevla_train_test_union_twice_" + pid);
  fs::remove_all(out);
  fs::remove_all(twice);
  const std::string script = std::string("python3 ") + SPACEVLA_UNION_SCRIPT;
  ASSERT_EQ(std::system((script + " --out " + out.string() + " " + tiny_dataset().string() + " 2>/dev/null").c_str()), 0);
  nlohmann::json collected, unioned;
  std::ifstream(tiny_dataset() / "dataset_statistics.json") >> collected;
  std::ifstream(out / "dataset_statistics.json") >> unioned;
  ASSERT_EQ(collected.size(), 1u);
  const std::string key = collected.begin().key();
  ASSERT_TRUE(unioned.contains(key)) << unioned.dump();
  EXPECT_EQ(unioned[key]["num_transitions"], collected[key]["num_transitions"]);
  EXPECT_EQ(unioned[key]["num_trajectories"], collected[key]["num_trajectories"]);
  EXPECT_EQ(unioned[key]["action"]["mask"], collected[key]["action"]["mask"]);
  for (const char* part : {"action", "proprio"})
    for (const char* stat : {"mean", "std", "min", "max", "q01", "q99"}) {
      const auto& a = collected[key][part][stat];
      const auto& b = unioned[key][part][stat];
      ASSERT_EQ(a.size(), 7u);
      ASSERT_EQ(b.size(), 7u);
      for (std::size_t k = 0; k < 7; ++k)
        EXPECT_NEAR(b[k].get<double>(), a[k].get<double>(), 1e-9) << part << " " << stat << " " << k;
    }
  // The closed loop's settings come along (train --eval-episodes and DAgger read them from the manifest).
  nlohmann::json collected_manifest, unioned_manifest;
  std::ifstream(tiny_dataset() / "dataset.json") >> collected_manifest;
  std::ifstream(out / "dataset.json") >> unioned_manifest;
  for (const char* k : {"anchors", "camera", "expert_step_m", "max_steps"})
    EXPECT_EQ(unioned_manifest["config"][k], collected_manifest["config"][k]) << k;
  const auto original = spacevla::tinyvla::load_dataset(tiny_dataset().string(), 32, 1);
  const auto through_links = spacevla::tinyvla::load_dataset(out.string(), 32, 1);
  EXPECT_EQ(through_links.episodes.size(), original.episodes.size());
  EXPECT_EQ(through_links.frames(true), original.frames(true));
  EXPECT_EQ(through_links.frames(false), original.frames(false));
  EXPECT_NE(std::system((script + " --out " + twice.string() + " " + tiny_dataset().string() + " " +
                         tiny_dataset().string() + " 2>/dev/null").c_str()), 0);
  EXPECT_FALSE(fs::exists(twice));
  fs::remove_all(out);
}

TEST(Train, ABrokenDatasetIsNamedAndNothingIsWritten) {
  const fs::path broken = fs::temp_directory_path() / ("spacevla_train_test_broken_data_" + std::to_string(::getpid()));
  fs::remove_all(broken);
  fs::copy(tiny_dataset(), broken, fs::copy_options::recursive);
  fs::remove(broken / "dataset_statistics.json");
  ex::TrainCommandOptions t = small_train("broken");
  t.data_dir = broken.string();
  testing::internal::CaptureStderr();
  EXPECT_EQ(ex::run_train(t), 2);
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("dataset_statistics.json"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(t.out_dir));
  // A missing frame is named too.
  fs::copy_file(tiny_dataset() / "dataset_statistics.json", broken / "dataset_statistics.json");
  for (const auto& e : fs::directory_iterator(broken))
    if (e.path().filename().string().rfind("episode_0001", 0) == 0) fs::remove(e.path() / "frames" / "marked" / "0003.png");
  testing::internal::CaptureStderr();
  EXPECT_EQ(ex::run_train(t), 2);
  const std::string err2 = testing::internal::GetCapturedStderr();
  EXPECT_NE(err2.find("0003.png"), std::string::npos) << err2;
  EXPECT_FALSE(fs::exists(t.out_dir));
  fs::remove_all(broken);
}
