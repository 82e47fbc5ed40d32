#include "collect.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <regex>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "dataset_stats.hpp"
#include "episode_json.hpp"
#include "progress.hpp"
#include "spacevla/anchor_server/engine.hpp"
#include "spacevla/projection/asset_catalog.hpp"
#include "spacevla/projection/image_io.hpp"
#include "spacevla/projection/pose.hpp"
#include "spacevla/loop/anchor_client.hpp"
#include "spacevla/loop/anchor_marker.hpp"
#include "spacevla/loop/episode_runner.hpp"
#include "spacevla/loop/label_motion.hpp"
#include "spacevla/sim_backend/simulator.hpp"
#include "spacevla/wire/convert.hpp"

namespace spacevla::experiments {

namespace fs = std::filesystem;
namespace pj = spacevla::projection;
namespace sb = spacevla::sim_backend;
using nlohmann::json;
using loop::AnchorClient;
using loop::AnchorMarker;

namespace {

constexpr uint64_t kAttemptStride = uint64_t{1} << 32;
// A grasp mark counts as directly visible when at least half of its footprint is seen directly (a
// glimpse of a pixel or two past an occluder is not).
constexpr double kDirectlyVisibleFraction = 0.5;
constexpr const char* kConfigFile = "collect_config.json";
constexpr const char* kCreatedKey = "created_utc";  // in collect_config.json: names the episode directories

std::string utc_timestamp() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char text[32];
  std::strftime(text, sizeof text, "%Y%m%dT%H%M%SZ", &tm);
  return text;
}

std::string frame_name(int step) {
  char name[16];
  std::snprintf(name, sizeof name, "%04d.png", step);
  return name;
}

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  if (!out.flush()) throw std::runtime_error("cannot write " + path.string());
}

json read_json(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read " + path.string());
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw std::runtime_error(path.string() + ": " + e.what());
  }
}

// Flushes the file system holding `dir`, so a renamed episode directory is never seen with empty
// files after a crash.
void sync_filesystem(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;
  ::syncfs(fd);
  ::close(fd);
}

constexpr const char* kActionConvention =
    "[dx dy dz droll dpitch dyaw gripper]: world-frame tcp translation (m), extrinsic world RPY about the tcp (rad), "
    "gripper command 0 closed / 1 open";
constexpr const char* kProprioConvention =
    "[x y z roll pitch yaw gripper_opening]: tcp position (world, m), extrinsic world RPY R = Rz Ry Rx (rad, roll in "
    "[0, 2 pi)), measured pad opening 0 closed / 1 open; the state each action was taken from";

// The top-level key of dataset_statistics.json (OpenVLA's unnorm_key) and the dataset's name: the
// no-anchor baseline gets its own, so both statistics files can sit side by side.
std::string dataset_key(const CollectOptions& o) { return o.anchors ? o.dataset_name : o.dataset_name + "_no_anchors"; }

// What shapes the data: a resumed collect must match it.
bool dart_enabled(const CollectOptions& o) { return o.dart_sigma_m > 0 || o.dart_sigma_rad > 0 || o.dart_false_close > 0; }

json config_json(const CollectOptions& o) {
  json config = {{"episodes", o.episodes},       {"seed", o.seed},           {"width", o.width},
          {"height", o.height},           {"camera", o.camera},       {"mask_mode", o.mode},
          {"anchors", o.anchors},         {"train_fraction", o.train_fraction},
          {"max_steps", o.max_steps},     {"max_attempts", o.max_attempts},
          {"expert_step_m", o.expert_step_m}, {"dataset_name", o.dataset_name}};
  // DART noise: recorded only when on, so a default dataset's files stay what they were before the
  // option existed (and a resume of one with noise asked for is refused, as with any other option).
  if (dart_enabled(o)) {
    config["dart_sigma_m"] = o.dart_sigma_m;
    config["dart_sigma_rad"] = o.dart_sigma_rad;
    if (o.dart_false_close > 0) config["dart_false_close"] = o.dart_false_close;
    if (o.dart_executable_only) config["dart_executable_only"] = true;
  }
  // Likewise recorded only when it differs from the expert's default.
  if (o.place_tolerance_m != sb::ExpertConfig{}.place_align_tol_m) config["place_tolerance_m"] = o.place_tolerance_m;
  if (o.depth) config["depth"] = true;
  if (o.grasp != "any") config["grasp"] = o.grasp;
  return config;
}

sb::CameraMotion camera_for(const std::string& camera, uint64_t seed) {
  if (camera != "random") return sb::parse_camera_motion(camera);
  static const sb::CameraMotion kChoices[] = {sb::CameraMotion::kStatic, sb::CameraMotion::kJitter,
                                              sb::CameraMotion::kOrbit};
  std::mt19937_64 rng(seed ^ 0xCA3E8A5ull);
  return kChoices[std::uniform_int_distribution<int>(0, 2)(rng)];
}

const char* camera_name(sb::CameraMotion m) {
  switch (m) {
    case sb::CameraMotion::kStatic: return "static";
    case sb::CameraMotion::kOrbit: return "orbit";
    case sb::CameraMotion::kJitter: return "jitter";
    case sb::CameraMotion::kScripted: return "scripted";
  }
  return "?";
}

void validate(const CollectOptions& o) {
  if (o.episodes < 1 || o.episodes > 9999) throw std::invalid_argument("--episodes: must be in [1, 9999]");
  if (o.workers < 1 || o.workers > 64) throw std::invalid_argument("--workers: must be in [1, 64]");
  if (o.width < 16 || o.height < 16 || o.width > 4096 || o.height > 4096) {
    throw std::invalid_argument("--size: width and height must be in [16, 4096]");
  }
  if (!(o.train_fraction >= 0 && o.train_fraction <= 1)) throw std::invalid_argument("--train-fraction: must be in [0, 1]");
  if (o.max_steps < 1) throw std::invalid_argument("--max-steps: must be >= 1");
  if (o.max_attempts < 1) throw std::invalid_argument("--attempts: must be >= 1");
  if (!(o.expert_step_m > 0.001 && o.expert_step_m <= 0.04)) {
    throw std::invalid_argument("--expert-step: must be in (0.001, 0.04] m (the controller clamps at 0.05)");
  }
  // At most a third of the controller's 0.05 m / 0.25 rad per-step clamps: the noise clipped there
  // would no longer be Gaussian.
  if (!(o.dart_sigma_m >= 0 && o.dart_sigma_m <= 0.015)) throw std::invalid_argument("--dart-sigma-m: must be in [0, 0.015] m");
  if (!(o.dart_sigma_rad >= 0 && o.dart_sigma_rad <= 0.08)) {
    throw std::invalid_argument("--dart-sigma-rad: must be in [0, 0.08] rad");
  }
  if (!(o.dart_false_close >= 0 && o.dart_false_close <= 1)) {
    throw std::invalid_argument("--dart-false-close: must be a probability in [0, 1]");
  }
  const sb::ExpertConfig expert_defaults;
  if (!(o.place_tolerance_m > 0 && o.place_tolerance_m <= expert_defaults.place_retry_m)) {
    char limit[32];
    std::snprintf(limit, sizeof limit, "%g", expert_defaults.place_retry_m);
    throw std::invalid_argument(std::string("--place-tolerance: must be in (0, ") + limit +
                                "] m (beyond the expert's touch-down retry distance it could retry forever)");
  }
  if (o.dart_executable_only && o.dart_sigma_m == 0 && o.dart_sigma_rad == 0) {
    throw std::invalid_argument("--dart-executable-only: applies to DART's motion noise (set --dart-sigma-m / --dart-sigma-rad)");
  }
  if (o.place_tolerance_m != expert_defaults.place_align_tol_m && !dart_enabled(o)) {
    throw std::invalid_argument("--place-tolerance: applies to the re-planning expert of DART collection only "
                                "(set --dart-sigma-m / --dart-sigma-rad / --dart-false-close)");
  }
  if (o.grasp != "any" && o.grasp != "side" && o.grasp != "top") {
    throw std::invalid_argument("--grasp: '" + o.grasp + "' is not any, side or top");
  }
  if (o.camera != "random") sb::parse_camera_motion(o.camera);  // throws naming the accepted ones
  loop::parse_mask_mode(o.mode);
}

// Episode index and attempt -> the seed it records (CollectOptions::grasp). The filtered episodes'
// first seeds are found once, up front (plan_episode's draws only, no simulation); a retry's seed
// when it is needed.
class SeedPlan {
 public:
  explicit SeedPlan(const CollectOptions& o) : o_(o) {
    if (o.grasp == "any") return;
    first_.reserve(static_cast<size_t>(o.episodes));
    uint64_t s = o.seed;
    for (int i = 0; i < o.episodes; ++i, ++s) {
      s = next_drawing(s, 1);
      first_.push_back(s);
    }
  }

  uint64_t seed(int index, int attempt) const {
    if (first_.empty()) return episode_seed(o_.seed, index, attempt);
    uint64_t s = first_.at(static_cast<size_t>(index));
    for (int a = 0; a < attempt; ++a) s = next_drawing(s + kAttemptStride, kAttemptStride);
    return s;
  }

 private:
  // The first of s, s + step, s + 2 step, ... whose episode has the asked grasp.
  uint64_t next_drawing(uint64_t s, uint64_t step) const {
    for (int scanned = 0; !seed_draws_grasp(s, o_.grasp, o_.assets_dir); s += step) {
      // Half the draws are side grasps: a thousand misses in a row is a broken catalog.
      if (++scanned >= 1000) throw std::runtime_error("--grasp " + o_.grasp + ": no such grasp in 1000 seeds' episodes");
    }
    return s;
  }

  const CollectOptions& o_;
  std::vector<uint64_t> first_;
};

bool demonstration_ok(const loop::EpisodeOutcome& r) { return r.clean_success() && r.actions_executed_as_given(); }

struct EpisodeResult {
  bool success = false;
  int attempts = 0;
  int first_attempt_success = 0;
};

// One worker's tools: a Simulator, and a marker on its own anchor-server scene.
class Worker {
 public:
  // `created_utc` names the episode directories (the dataset's creation time: a resume names its
  // episodes as the interrupted run would have). Without anchors no anchor client is made at all.
  // `engine`: collect's own anchor server, called in process; null with --server (over gRPC).
  Worker(const CollectOptions& o, const SeedPlan& seeds, anchor_server::AnchorEngine* engine, const std::string& address,
         int id, std::string created_utc)
      : options_(o), seeds_(seeds), created_utc_(std::move(created_utc)), sim_(sim_options(o)) {
    if (!o.anchors) return;
    client_ = engine != nullptr ? std::make_unique<AnchorClient>(*engine) : std::make_unique<AnchorClient>(address, o.token);
    // Scene ids carry the pid: two collects may share one --server.
    marker_ = std::make_unique<AnchorMarker>(*client_, "collect_" + std::to_string(::getpid()) + "_w" + std::to_string(id),
                                             loop::MarkerOptions{loop::parse_mask_mode(o.mode), 0.5});
  }

  EpisodeResult collect(int index, const fs::path& out_dir) {
    EpisodeResult outcome;
    const fs::path partial = out_dir / ("." + episode_prefix(index) + ".partial");
    for (int attempt = 0; attempt < options_.max_attempts; ++attempt) {
      fs::remove_all(partial);
      const bool last_attempt = attempt + 1 == options_.max_attempts;
      ++outcome.attempts;
      const bool ok = record(index, attempt, partial);
      if (attempt == 0) outcome.first_attempt_success = ok;
      if (ok || last_attempt) {
        outcome.success = ok;
        sync_filesystem(partial);
        fs::rename(partial, out_dir / (episode_prefix(index) + "_" + created_utc_));
        return outcome;
      }
    }
    return outcome;
  }

 private:
  static sb::SimOptions sim_options(const CollectOptions& o) {
    sb::SimOptions s;
    s.assets_dir = o.assets_dir;
    s.rules.time_limit_s = sb::time_limit_for_steps(o.max_steps);
    return s;
  }

  // One attempt into `dir`; true when the demonstration succeeded by the task rules.
  bool record(int index, int attempt, const fs::path& dir) {
    const uint64_t seed = seeds_.seed(index, attempt);
    sb::EpisodeConfig config;
    config.seed = seed;
    config.camera_motion = camera_for(options_.camera, seed);
    config.width = options_.width;
    config.height = options_.height;
    config.want_depth = options_.depth;  // (the runner asks for it too when it marks frames)
    sb::ExpertConfig expert;
    expert.max_step_m = options_.expert_step_m;
    // With DART noise the executed motion is not the expert's: it must re-plan from the measured state
    // every step, so that each recorded (clean) action is its correction from where the robot is.
    expert.plan_from_measured = dart_enabled(options_);
    expert.place_align_tol_m = options_.place_tolerance_m;
    loop::ExpertSource expert_source(expert);
    loop::RunOptions run;
    run.max_steps = options_.max_steps;
    run.noise.translation_sigma_m = options_.dart_sigma_m;
    run.noise.rotation_sigma_rad = options_.dart_sigma_rad;
    run.noise.false_close_probability = options_.dart_false_close;
    run.noise.seed = options_.seed;
    run.noise.executable_only = options_.dart_executable_only;

    fs::create_directories(dir / "frames" / "raw");
    fs::create_directories(dir / "frames" / "marked");
    if (options_.depth) fs::create_directories(dir / "frames" / "depth");
    std::ofstream trajectory(dir / "trajectory.jsonl");
    std::ofstream train(dir / "openvla_train.jsonl");
    const std::string instruction = options_.anchors ? loop::kAnchorInstruction : loop::kNoAnchorInstruction;
    run.instruction = instruction;
    json frames = json::array();
    int frame_count = 0;
    if (marker_) {
      // Anchor ids from the dataset and the seed, not random: the files are the same bytes whenever
      // this episode is recorded (a resume), and two datasets sharing one --server do not collide.
      const std::string id = "ds" + created_utc_ + "_s" + std::to_string(seed);
      marker_->set_anchor_ids(id + "_grasp", id + "_place");
    }
    IntentCounts intent;  // this episode's grasp intent before the grasp
    // Each step's label is the expert's clean action; with DART noise the executed one (stepped) is
    // recorded beside it as executed_action.
    const bool dart = dart_enabled(options_);
    loop::EpisodeRunner runner(sim_, marker_.get());
    const loop::EpisodeOutcome result = runner.run(config, expert_source, run, [&](const loop::StepRecord& r) {
          const int k = r.obs.step_index;
          const std::string name = frame_name(k);
          pj::write_png_rgb((dir / "frames" / "raw" / name).string(), r.obs.frame.rgb);
          pj::write_png_rgb((dir / "frames" / "marked" / name).string(), r.marked);
          if (options_.depth) {
            if (r.obs.frame.depth_m.empty())
              throw std::runtime_error("collect --depth: the simulator rendered no depth for step " + std::to_string(k));
            pj::write_png_depth_mm((dir / "frames" / "depth" / name).string(), r.obs.frame.depth_m);
          }
          ++frame_count;
          json row = {{"step", k},
                      {"time_s", r.obs.time_s},
                      {"joint_positions_rad", r.obs.joint_positions_rad},
                      {"T_world_tcp", pose_json(r.obs.T_world_tcp)},
                      {"gripper_opening", r.obs.gripper_opening},
                      {"action", r.has_action ? json(r.label) : json(nullptr)},
                      {"gripper_command", r.has_action ? json(r.label[6]) : json(nullptr)},
                      {"stage", policy::to_string(r.stage)},
                      {"expert_phase", r.actor_phase},
                      {"T_world_object", pose_json(r.obs.T_world_object)},
                      {"events", events_json(r.obs.events)}};
          if (dart) row["executed_action"] = r.has_action ? json(r.executed) : json(nullptr);
          trajectory << row.dump() << '\n';
          json masks = json::array();
          for (const v1::AnchorMask& m : r.masks.masks()) masks.push_back(mask_json(m));
          if (options_.anchors && r.stage != policy::TaskStage::kPostGrasp) {
            ++intent.pre_grasp_frames;
            for (const v1::AnchorMask& m : r.masks.masks()) {
              if (m.kind() != v1::GRASP) continue;
              intent.shown_frames += m.pixel_count() + m.hidden_pixel_count() > 0;  // GHOST draws both
              intent.visible_frames += m.visible_fraction() >= kDirectlyVisibleFraction;
            }
          }
          frames.push_back({{"step", k}, {"camera", camera_json(r.obs.camera)}, {"masks", masks}});
          if (r.has_action) {
            train << json{{"image", "frames/marked/" + name}, {"instruction", instruction}, {"action", r.label}}.dump()
                  << '\n';
          }
        });
    if (result.failed()) {  // the anchor server or the simulator failed: not a demonstration to re-draw
      throw std::runtime_error(episode_prefix(index) + " (seed " + std::to_string(seed) + "): " +
                               loop::to_string(result.reason) + ": " + result.message);
    }
    trajectory.close();
    train.close();
    if (!trajectory || !train) throw std::runtime_error("cannot write the episode files in " + dir.string());

    const sb::EpisodeInfo& e = sim_.episode();
    // The anchors' parents as the anchor server's scene holds them, so that an anchor can be
    // re-derived from the files alone: T_world_anchor = T_world_parent * T_parent_anchor (the object
    // at its initial pose here; its pose per frame is in trajectory.jsonl).
    json scene_objects = json::array();
    const v1::CreateSceneRequest scene = loop::tabletop_scene_request("", e.object, sb::object_pose(e.spec));
    for (const v1::SceneObject& so : scene.objects()) {
      pj::Isometry3d T_world_parent = pj::Isometry3d::Identity();
      const std::string error = wire::from_proto(so.t_world_object(), "T_world_object", &T_world_parent);
      if (!error.empty()) throw std::logic_error(error);
      scene_objects.push_back({{"object_id", so.object_id()}, {"asset", so.asset()}, {"T_world_object", pose_json(T_world_parent)}});
    }
    json annotations = {{"grasp_anchor", marker_ ? anchor_json(marker_->grasp_anchor()) : json(nullptr)},
                        {"place_anchor", marker_ ? anchor_json(marker_->place_anchor()) : json(nullptr)},
                        {"scene_objects", std::move(scene_objects)},
                        {"grasp_anchor_p_object", {e.anchors.p_object_grasp.x(), e.anchors.p_object_grasp.y(),
                                                   e.anchors.p_object_grasp.z()}},
                        {"place_anchor_p_world", {e.anchors.p_world_place.x(), e.anchors.p_world_place.y(),
                                                  e.anchors.p_world_place.z()}},
                        {"mask_mode", options_.mode},
                        {"frames", std::move(frames)}};
    write_text(dir / "annotations.json", annotations.dump(1) + "\n");
    const sb::TaskEvents& ev = result.events;
    json metadata = {{"episode", index},
                     {"seed", seed},
                     {"attempt", attempt},
                     {"object", e.object},
                     {"affordance", e.affordance},
                     {"T_world_object_initial", pose_json(sb::object_pose(e.spec))},
                     {"grasp_radius_m", e.anchors.grasp_radius_m},
                     {"place_radius_m", e.anchors.place_radius_m},
                     {"camera", camera_name(config.camera_motion)},
                     {"width", options_.width},
                     {"height", options_.height},
                     {"mask_mode", options_.mode},
                     {"anchors", options_.anchors},
                     {"instruction", instruction},
                     {"control_rate_hz", 10},
                     {"frames", frame_count},
                     {"steps", result.steps},
                     // A demonstration: the task done cleanly, and every action executed as given
                     // (so each is the motion that followed it).
                     {"expert_success", demonstration_ok(result)},
                     {"actions_executed_as_given", result.actions_executed_as_given()},
                     {"task_success", ev.place_success},
                     {"object_disturbed_before_grasp", result.disturbed_before_grasp},
                     {"last_expert_phase", result.last_phase},
                     {"max_contacts", result.max_contacts},
                     {"max_constraint_rows", result.max_constraint_rows},
                     {"controller",
                      {{"clamped_steps", result.clamped_steps},
                       {"speed_limited_steps", result.speed_limited_steps},
                       {"reanchored_steps", result.reanchored_steps}}},
                     {"grasp_intent", options_.anchors ? json{{"pre_grasp_frames", intent.pre_grasp_frames},
                                                             {"shown_frames", intent.shown_frames},
                                                             {"visible_frames", intent.visible_frames}}
                                                       : json(nullptr)},
                     {"events", events_json(ev)},
                     {"action_convention", kActionConvention}};
    // Only with the option on, so that other datasets' files stay what they were.
    if (options_.dart_executable_only) metadata["controller"]["noise_withheld_steps"] = result.noise_withheld_steps;
    write_text(dir / "metadata.json", metadata.dump(2) + "\n");
    return demonstration_ok(result);
  }

  const CollectOptions& options_;
  const SeedPlan& seeds_;
  const std::string created_utc_;
  sb::Simulator sim_;
  std::unique_ptr<AnchorClient> client_;  // null without anchors
  std::unique_ptr<AnchorMarker> marker_;
};

// index -> directory name of the complete episodes in out_dir; removes partial ones.
std::map<int, std::string> scan_episodes(const fs::path& out_dir) {
  static const std::regex complete(R"(episode_(\d{4,})_\d{8}T\d{6}Z)");
  static const std::regex partial(R"(\.episode_\d{4,}\.partial)");
  std::map<int, std::string> found;
  for (const fs::directory_entry& entry : fs::directory_iterator(out_dir)) {
    const std::string name = entry.path().filename().string();
    std::smatch m;
    if (std::regex_match(name, partial)) {
      fs::remove_all(entry.path());  // an interrupted episode: collected again
    } else if (entry.is_directory() && std::regex_match(name, m, complete) &&
               fs::exists(entry.path() / "metadata.json")) {
      const int index = std::stoi(m[1]);
      if (found.count(index)) throw std::runtime_error(out_dir.string() + " holds episode " + std::to_string(index) + " twice");
      found[index] = name;
    }
  }
  return found;
}

// preview.png: the first kPreviewEpisodes episodes at a glance, each by its marked frame a third of
// the way in (the anchors still both drawn, the arm on its way), captioned with index, object and
// affordance.
constexpr int kPreviewEpisodes = 24;
void write_preview(const fs::path& out_dir, const std::map<int, std::string>& episodes, int n) {
  std::vector<cv::Mat3b> tiles;
  for (const auto& [index, name] : episodes) {
    if (index >= n || static_cast<int>(tiles.size()) >= kPreviewEpisodes) break;
    const json meta = read_json(out_dir / name / "metadata.json");
    const int frame = meta.at("frames").get<int>() / 3;
    cv::Mat3b tile = pj::read_png_rgb((out_dir / name / "frames" / "marked" / frame_name(frame)).string());
    if (tile.cols < 160) cv::resize(tile, tile, cv::Size(), 160.0 / tile.cols, 160.0 / tile.cols, cv::INTER_NEAREST);
    const std::string caption = std::to_string(index) + " " + meta.at("object").get<std::string>() + " " +
                                meta.at("affordance").get<std::string>() +
                                (meta.at("expert_success").get<bool>() ? "" : " FAILED");
    cv::putText(tile, caption, cv::Point(4, 12), cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(255, 255, 255), 1,
                cv::LINE_AA);
    tiles.push_back(tile);
  }
  if (tiles.empty()) return;
  // Tiles of one size (all episodes share --size).
  pj::write_png_rgb((out_dir / "preview.png").string(), pj::contact_sheet(tiles, std::min<int>(6, tiles.size())));
}

// dataset.json, the split jsonl files and dataset_statistics.json, from what is on disk.
void write_dataset_files(const CollectOptions& o, const fs::path& out_dir, CollectSummary* summary) {
  const std::map<int, std::string> episodes = scan_episodes(out_dir);
  const std::vector<int> train = train_episode_indices(o.episodes, o.train_fraction, o.seed);
  std::ofstream train_jsonl(out_dir / "openvla_train.jsonl"), val_jsonl(out_dir / "openvla_val.jsonl");
  std::vector<ActionRow> train_actions;
  std::vector<ProprioRow> train_proprio;
  size_t train_trajectories = 0;
  // Every included step's label against the motion that followed it, from the files themselves.
  std::vector<double> label_translation_m, label_rotation_rad;
  double max_drift_m = 0;
  int episodes_drift_over_1cm = 0;
  std::map<std::string, int> camera_mix;
  json manifest = json::array();
  std::map<std::string, std::pair<int, int>> per_affordance;
  int train_count = 0, val_count = 0;
  summary->frames = 0;
  summary->failed_episodes = 0;
  summary->intent.clear();
  for (const auto& [index, name] : episodes) {
    if (index >= o.episodes) continue;  // collected by a larger earlier run: not part of this dataset
    const json meta = read_json(out_dir / name / "metadata.json");
    const bool is_train = std::binary_search(train.begin(), train.end(), index);
    const bool ok = meta.at("expert_success").get<bool>();
    summary->frames += meta.at("frames").get<long>();
    summary->failed_episodes += !ok;
    const std::string affordance = meta.at("object").get<std::string>() + "/" + meta.at("affordance").get<std::string>();
    auto& pa = per_affordance[affordance];
    pa.first += ok;
    ++pa.second;
    if (ok && meta.contains("grasp_intent") && meta.at("grasp_intent").is_object()) {
      const json& gi = meta.at("grasp_intent");
      IntentCounts& c = summary->intent[affordance];
      c.pre_grasp_frames += gi.at("pre_grasp_frames").get<long>();
      c.shown_frames += gi.at("shown_frames").get<long>();
      c.visible_frames += gi.at("visible_frames").get<long>();
      ++c.episodes;
      c.episodes_never_visible += gi.at("visible_frames").get<long>() == 0;
    }
    manifest.push_back({{"episode", index},
                        {"directory", name},
                        {"split", ok ? (is_train ? "train" : "val") : "excluded"},
                        {"object", meta.at("object")},
                        {"affordance", meta.at("affordance")},
                        {"camera", meta.at("camera")},
                        {"seed", meta.at("seed")},
                        {"attempt", meta.at("attempt")},
                        {"expert_success", ok},
                        {"frames", meta.at("frames")}});
    if (!ok) continue;
    (is_train ? train_count : val_count) += 1;
    camera_mix[meta.at("camera").get<std::string>()] += 1;
    {
      std::ifstream trajectory(out_dir / name / "trajectory.jsonl");
      loop::LabelMotionTracker tracker;
      std::optional<json> previous;
      for (std::string line; std::getline(trajectory, line);) {
        json row = json::parse(line);
        const Eigen::Isometry3d T_world_tcp = pose_from_json(row.at("T_world_tcp"), name + " T_world_tcp");
        if (previous) {
          // The executed action (DART: the label plus its noise) is what the motion followed.
          const char* executed = previous->contains("executed_action") ? "executed_action" : "action";
          tracker.add(pose_from_json(previous->at("T_world_tcp"), name + " T_world_tcp"),
                      previous->at(executed).get<sb::Action>(), T_world_tcp);
        }
        if (row.at("action").is_null()) break;
        if (is_train) train_proprio.push_back(proprio_row(T_world_tcp, row.at("gripper_opening").get<double>()));
        previous = std::move(row);
      }
      const auto& t = tracker.translation_errors_m();
      const auto& r = tracker.rotation_errors_rad();
      label_translation_m.insert(label_translation_m.end(), t.begin(), t.end());
      label_rotation_rad.insert(label_rotation_rad.end(), r.begin(), r.end());
      max_drift_m = std::max(max_drift_m, tracker.max_drift_m());
      episodes_drift_over_1cm += tracker.max_drift_m() > 0.01;
    }
    std::ifstream in(out_dir / name / "openvla_train.jsonl");
    std::string line;
    bool any = false;
    while (std::getline(in, line)) {
      json row = json::parse(line);
      row["image"] = name + "/" + row.at("image").get<std::string>();
      (is_train ? train_jsonl : val_jsonl) << row.dump() << '\n';
      if (is_train) {
        train_actions.push_back(row.at("action").get<ActionRow>());
        any = true;
      }
    }
    train_trajectories += any;
  }
  write_preview(out_dir, episodes, o.episodes);
  if (train_proprio.size() != train_actions.size()) {
    throw std::runtime_error(out_dir.string() + ": the training episodes' trajectory.jsonl and openvla_train.jsonl "
                             "disagree on the number of actions");
  }
  json stats = json::object();
  json outside = nullptr;
  if (!train_actions.empty()) {
    const ActionStatistics action_stats = compute_action_statistics(train_actions, train_trajectories);
    stats[dataset_key(o)] = to_json(action_stats, compute_action_statistics(train_proprio, train_trajectories));
    outside = fraction_outside_q01_q99(train_actions, action_stats);
  }
  write_text(out_dir / "dataset_statistics.json", stats.dump(2) + "\n");
  auto sorted = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v;
  };
  json label_motion = nullptr;
  if (!label_translation_m.empty()) {
    const std::vector<double> t = sorted(label_translation_m), r = sorted(label_rotation_rad);
    label_motion = {{"steps", t.size()},
                    {"translation_error_m",
                     {{"p50", quantile_sorted(t, 0.5)}, {"p99", quantile_sorted(t, 0.99)}, {"max", t.back()}}},
                    {"rotation_error_rad",
                     {{"p50", quantile_sorted(r, 0.5)}, {"p99", quantile_sorted(r, 0.99)}, {"max", r.back()}}},
                    {"max_episode_drift_m", max_drift_m},
                    {"episodes_drift_over_1cm", episodes_drift_over_1cm}};
  }
  json affordances = json::object();
  for (const auto& [k, v] : per_affordance) {
    affordances[k] = {{"expert_success", v.first}, {"episodes", v.second}};
    // The grasp intent over the successful episodes' pre-grasp frames: shown in any form (the
    // ghost included) and directly visible.
    if (auto it = summary->intent.find(k); it != summary->intent.end() && it->second.pre_grasp_frames > 0) {
      const IntentCounts& c = it->second;
      affordances[k]["grasp_intent"] = {
          {"pre_grasp_frames", c.pre_grasp_frames},
          {"shown_fraction", static_cast<double>(c.shown_frames) / c.pre_grasp_frames},
          {"visible_fraction", static_cast<double>(c.visible_frames) / c.pre_grasp_frames},
          {"episodes_never_visible", c.episodes_never_visible}};
    }
  }
  write_text(out_dir / "dataset.json",
             json{{"name", dataset_key(o)},
                  {"config", config_json(o)},
                  {"episodes", manifest},
                  {"train_episodes", train_count},
                  {"val_episodes", val_count},
                  {"excluded_episodes", summary->failed_episodes},
                  {"frames", summary->frames},
                  {"per_affordance", affordances},
                  {"camera_mix", camera_mix},
                  // Each included step's action against the tcp motion that followed it
                  // (loop/label_motion.hpp), from trajectory.jsonl.
                  {"label_motion", label_motion},
                  // Per action dimension, the fraction of training actions outside the training
                  // split's [q01, q99] (what OpenVLA's BOUNDS_Q99 normalisation clips).
                  {"action_outside_q01_q99", outside},
                  {"action_convention", kActionConvention},
                  {"proprio_convention", kProprioConvention}}
                     .dump(1) +
                 "\n");
  if (!train_jsonl.flush() || !val_jsonl.flush()) throw std::runtime_error("cannot write the split jsonl files");
}

}  // namespace

uint64_t episode_seed(uint64_t base_seed, int index, int attempt) {
  return base_seed + static_cast<uint64_t>(index) + static_cast<uint64_t>(attempt) * kAttemptStride;
}

bool seed_draws_grasp(uint64_t seed, const std::string& kind, const std::string& assets_dir) {
  if (kind == "any") return true;
  if (kind != "side" && kind != "top") throw std::invalid_argument("grasp kind '" + kind + "' is not any, side or top");
  sb::EpisodeConfig config;
  config.seed = seed;
  sb::SimOptions sim;
  sim.assets_dir = assets_dir;
  const sb::EpisodeInfo episode = sb::plan_episode(config, sim);
  const bool side = pj::AssetCatalog(assets_dir).object(episode.object).grasp(episode.affordance).from_the_side();
  return side == (kind == "side");
}

std::string episode_prefix(int index) {
  char name[32];
  std::snprintf(name, sizeof name, "episode_%04d", index);
  return name;
}

std::vector<int> train_episode_indices(int n, double train_fraction, uint64_t seed) {
  std::vector<int> order(static_cast<size_t>(std::max(n, 0)));
  for (int i = 0; i < n; ++i) order[i] = i;
  std::mt19937_64 rng(seed ^ 0x5B1170ull);
  for (int i = n - 1; i > 0; --i) std::swap(order[i], order[std::uniform_int_distribution<int>(0, i)(rng)]);
  const int train = static_cast<int>(std::lround(n * train_fraction));
  std::vector<int> result(order.begin(), order.begin() + train);
  std::sort(result.begin(), result.end());
  return result;
}

CollectSummary run_collect(const CollectOptions& options) {
  validate(options);
  const auto t0 = std::chrono::steady_clock::now();
  const fs::path out_dir = options.out_dir;
  fs::create_directories(out_dir);
  json config = config_json(options);
  const fs::path config_path = out_dir / kConfigFile;
  std::string created_utc = utc_timestamp();
  if (fs::exists(config_path)) {
    json existing = read_json(config_path);
    if (existing.contains(kCreatedKey)) {
      created_utc = existing.at(kCreatedKey).get<std::string>();
      if (!std::regex_match(created_utc, std::regex(R"(\d{8}T\d{6}Z)")))
        throw std::runtime_error(config_path.string() + ": created_utc '" + created_utc + "' is not YYYYMMDDTHHMMSSZ");
    }
    json a = existing, b = config;
    a.erase("episodes");  // a resume may ask for more (or fewer) episodes of the same dataset
    b.erase("episodes");
    a.erase(kCreatedKey);
    if (a != b) {
      throw std::runtime_error(out_dir.string() + " holds a dataset collected with other options (" + existing.dump() +
                               "); pass a fresh --out or the same options");
    }
  }
  config[kCreatedKey] = created_utc;
  write_text(config_path, config.dump(2) + "\n");

  const std::map<int, std::string> done = scan_episodes(out_dir);
  const SeedPlan seeds(options);
  std::vector<int> pending;
  for (int i = 0; i < options.episodes; ++i) {
    if (!done.count(i)) pending.push_back(i);
  }
  CollectSummary summary;
  summary.episodes = options.episodes;
  summary.resumed = options.episodes - static_cast<int>(pending.size());

  // Without --server, collect's own anchor engine, called in process by every worker (the engine is
  // thread-safe; each worker marks its own scene).
  std::unique_ptr<anchor_server::AnchorEngine> engine;
  const std::string address = options.server;
  const fs::path db = out_dir / ".collect_anchors.db";
  if (address.empty() && options.anchors && !pending.empty()) {
    anchor_server::EngineOptions engine_options;
    engine_options.db_path = db.string();
    engine_options.assets_dir = options.assets_dir;
    for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(engine_options.db_path + suffix);
    engine = std::make_unique<anchor_server::AnchorEngine>(engine_options);
  }

  if (!pending.empty()) {
    const int workers = std::min<int>(options.workers, static_cast<int>(pending.size()));
    if (options.progress) {
      std::fprintf(stderr, "collect: %zu episode(s) to record into %s with %d worker(s)%s\n", pending.size(),
                   out_dir.c_str(), workers, summary.resumed ? " (resuming)" : "");
    }
    std::optional<Progress> progress;
    if (options.progress) progress.emplace("collect", options.episodes, summary.resumed);
    std::atomic<size_t> next{0};
    std::atomic<bool> stop{false};
    std::mutex mutex;
    std::exception_ptr failure;
    auto work = [&](int id) {
      try {
        Worker worker(options, seeds, engine.get(), address, id, created_utc);
        for (size_t k; !stop && (k = next++) < pending.size();) {
          const int index = pending[k];
          const EpisodeResult outcome = worker.collect(index, out_dir);
          {
            std::lock_guard<std::mutex> lock(mutex);
            ++summary.collected;
            summary.attempts += outcome.attempts;
            summary.first_attempt_successes += outcome.first_attempt_success;
          }
          std::ostringstream note;
          note << episode_prefix(index) << (outcome.success ? " ok" : " FAILED") << " (" << outcome.attempts
               << (outcome.attempts == 1 ? " attempt)" : " attempts)");
          if (progress) progress->advance(note.str());
        }
      } catch (...) {
        std::lock_guard<std::mutex> lock(mutex);
        if (!failure) failure = std::current_exception();
        stop = true;
      }
    };
    std::vector<std::thread> threads;
    for (int id = 0; id < workers; ++id) threads.emplace_back(work, id);
    for (std::thread& t : threads) t.join();
    if (progress) progress->finish();
    if (failure) std::rethrow_exception(failure);
  }
  engine.reset();
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db.string() + suffix);

  write_dataset_files(options, out_dir, &summary);
  summary.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

}  // namespace spacevla::experiments
