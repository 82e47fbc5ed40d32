#include "closed_loop.hpp"

#include <atomic>
#include <filesystem>
#include <fstream>
#include <unistd.h>
#include <mutex>
#include <optional>
#include <nlohmann/json.hpp>
#include <thread>

#include "spacevla/anchor_server/engine.hpp"
#include "spacevla/loop/action_source.hpp"
#include "spacevla/loop/anchor_client.hpp"
#include "spacevla/loop/episode_runner.hpp"
#include "spacevla/tinyvla/features.hpp"

namespace spacevla::experiments {
namespace fs = std::filesystem;

int ClosedLoopSummary::full_successes() const {
  int n = 0;
  for (const auto& e : episodes) n += e.full_success ? 1 : 0;
  return n;
}
int ClosedLoopSummary::grasp_successes() const {
  int n = 0;
  for (const auto& e : episodes) n += e.grasp_success ? 1 : 0;
  return n;
}
nlohmann::json episode_json(const ClosedLoopEpisode& e) {
  return {{"seed", e.seed},
          {"object", e.object},
          {"affordance", e.affordance},
          {"grasp_success", e.grasp_success},
          {"full_success", e.full_success},
          {"grasp_distance_m", e.grasp_distance_m},
          {"place_distance_m", e.place_distance_m},
          {"closest_to_grasp_m", e.closest_to_grasp_m},
          {"first_close_from_grasp_m", e.first_close_from_grasp_m},
          {"steps", e.steps},
          {"end", e.end_reason},
          {"message", e.message}};
}

double ClosedLoopSummary::success_rate() const {
  return episodes.empty() ? 0.0 : double(full_successes()) / double(episodes.size());
}

namespace {

// Runs every seed of `options` on `workers` threads; `episode(i, runner, policy, record)` does one.
struct Pool {
  const ClosedLoopOptions& options;
  std::unique_ptr<anchor_server::AnchorEngine> engine;
  std::string db_path;

  explicit Pool(const ClosedLoopOptions& o) : options(o) {
    if (!o.anchors) return;
    db_path = (fs::temp_directory_path() / ("spacevla_closed_loop_" + std::to_string(::getpid()) + "_" +
                                            std::to_string(reinterpret_cast<std::uintptr_t>(this)) + ".db"))
                  .string();
    anchor_server::EngineOptions eo;
    eo.db_path = db_path;
    eo.assets_dir = o.assets_dir;
    engine = std::make_unique<anchor_server::AnchorEngine>(eo);
  }
  ~Pool() {
    engine.reset();
    if (!db_path.empty())
      for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db_path + suffix);
  }

  template <typename Fn>
  void run(const PolicyFactory& make_policy, Fn&& one) {
    std::atomic<std::size_t> next{0};
    std::mutex error_mutex;
    std::exception_ptr error;
    auto work = [&](int id) {
      try {
        sim_backend::SimOptions so;
        so.assets_dir = options.assets_dir;
        so.rules.time_limit_s = sim_backend::time_limit_for_steps(options.max_steps);
        sim_backend::Simulator sim(so);
        std::unique_ptr<loop::AnchorClient> client;
        std::unique_ptr<loop::AnchorMarker> marker;
        if (engine) {
          client = std::make_unique<loop::AnchorClient>(*engine);
          marker = std::make_unique<loop::AnchorMarker>(
              *client, "closed_loop_" + std::to_string(::getpid()) + "_w" + std::to_string(id), options.marker);
        }
        loop::EpisodeRunner runner(sim, marker.get());
        std::unique_ptr<policy::Policy> policy = make_policy();
        for (;;) {
          const std::size_t i = next++;
          if (i >= options.seeds.size()) return;
          one(i, runner, *policy);
        }
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
        next = options.seeds.size();
      }
    };
    std::vector<std::thread> threads;
    const int workers = std::max(1, std::min<int>(options.workers, static_cast<int>(options.seeds.size())));
    for (int w = 0; w < workers; ++w) threads.emplace_back(work, w);
    for (auto& t : threads) t.join();
    if (error) std::rethrow_exception(error);
  }
};

sim_backend::EpisodeConfig episode_config(const ClosedLoopOptions& o, uint64_t seed) {
  sim_backend::EpisodeConfig c;
  c.seed = seed;
  c.camera_motion = o.camera;
  c.width = o.width;
  c.height = o.height;
  return c;
}

// The TCP against the grasp anchor over an episode.
struct GripperTrack {
  double closest_m = -1;
  double first_close_m = -1;
  void update(const sim_backend::Simulator& sim, const loop::StepRecord& r) {
    if (r.stage != policy::TaskStage::kPreGrasp) return;
    const Eigen::Vector3d p_grasp = r.obs.T_world_object * sim.episode().anchors.p_object_grasp;
    const double d = (r.obs.T_world_tcp.translation() - p_grasp).norm();
    if (closest_m < 0 || d < closest_m) closest_m = d;
    if (first_close_m < 0 && r.has_action && !policy::gripper_commands_open(r.executed[policy::kGripper]))
      first_close_m = d;
  }
  void fill(ClosedLoopEpisode* e) const {
    e->closest_to_grasp_m = closest_m;
    e->first_close_from_grasp_m = first_close_m;
  }
};

ClosedLoopEpisode episode_record(uint64_t seed, const sim_backend::Simulator& sim, const loop::EpisodeOutcome& out,
                                 double act_ms_sum) {
  ClosedLoopEpisode e;
  e.seed = seed;
  e.object = sim.episode().object;
  e.affordance = sim.episode().affordance;
  e.grasp_success = out.events.grasp_success;
  e.full_success = !out.failed() && out.events.place_success;
  e.grasp_distance_m = out.events.grasp_distance_m;
  e.place_distance_m = out.events.place_distance_m;
  e.steps = out.steps;
  e.end_reason = loop::to_string(out.reason);
  e.message = out.message;
  e.mean_act_ms = out.steps > 0 ? act_ms_sum / out.steps : 0;
  return e;
}

}  // namespace

sim_backend::ExpertConfig labelling_expert(const ClosedLoopOptions& o) {
  sim_backend::ExpertConfig c;
  c.plan_from_measured = true;
  c.funnel = o.labeller_funnel;
  c.max_step_m = o.labeller_step_m;
  c.place_align_tol_m = o.labeller_place_tolerance_m;
  return c;
}

DatasetLoopSettings loop_settings_from_manifest(const nlohmann::json& manifest, std::size_t max_val_seeds) {
  DatasetLoopSettings s;
  for (const auto& e : manifest.value("episodes", nlohmann::json::array()))
    if (e.value("split", "") == "val" && s.val_seeds.size() < max_val_seeds) s.val_seeds.push_back(e.value("seed", uint64_t{0}));
  if (manifest.contains("config")) {
    const auto& config = manifest["config"];
    s.anchors = config.value("anchors", s.anchors);
    s.labeller_step_m = config.value("expert_step_m", s.labeller_step_m);
    // Absent in datasets collected at the expert's default (collect records it only when it differs).
    s.labeller_place_tolerance_m = config.value("place_tolerance_m", s.labeller_place_tolerance_m);
  }
  return s;
}

ClosedLoopSummary run_closed_loop(const PolicyFactory& make_policy, const ClosedLoopOptions& options,
                                  const std::function<void(const ClosedLoopEpisode&)>& on_episode) {
  ClosedLoopSummary summary;
  summary.episodes.resize(options.seeds.size());
  std::mutex mutex;
  std::ofstream trace;
  if (!options.trace_path.empty()) {
    trace.open(options.trace_path);
    if (!trace) throw std::runtime_error("cannot write the trace " + options.trace_path);
  }
  Pool pool(options);
  pool.run(make_policy, [&](std::size_t i, loop::EpisodeRunner& runner, policy::Policy& policy) {
    loop::PolicySource actor(policy);
    loop::RunOptions ro;
    ro.max_steps = options.max_steps;
    std::optional<loop::ExpertSource> expert;  // the trace's labeller, only when tracing
    if (trace.is_open()) ro.labeller = &expert.emplace(labelling_expert(options));
    double act_ms = 0;
    GripperTrack track;
    std::string lines;
    const auto out = runner.run(episode_config(options, options.seeds[i]), actor, ro, [&](const loop::StepRecord& r) {
      act_ms += r.act_ms;
      track.update(runner.simulator(), r);
      if (!trace.is_open() || !r.has_action) return;
      const auto& anchors = runner.simulator().episode().anchors;
      const Eigen::Vector3d p_grasp = r.obs.T_world_object * anchors.p_object_grasp;
      const Eigen::Vector3d offset = r.obs.T_world_tcp.translation() - p_grasp;
      // The object frame's origin (its base centre) from the place anchor: where a carried object is
      // against where it belongs (its z: the base's height above the table top).
      const Eigen::Vector3d to_place = r.obs.T_world_object.translation() - anchors.p_world_place;
      const Eigen::Vector3d& p_tcp = r.obs.T_world_tcp.translation();
      lines += nlohmann::json{{"seed", options.seeds[i]},
                              {"step", r.step_index},
                              {"stage", policy::to_string(r.stage)},
                              {"tcp_m", {p_tcp.x(), p_tcp.y(), p_tcp.z()}},
                              {"tcp_minus_grasp_m", {offset.x(), offset.y(), offset.z()}},
                              {"object_minus_place_m", {to_place.x(), to_place.y(), to_place.z()}},
                              {"gripper_opening", r.obs.gripper_opening},
                              {"executed", r.executed},
                              {"expert", r.label},
                              {"expert_phase", r.labeller_phase}}
                   .dump() +
               "\n";
    });
    ClosedLoopEpisode e = episode_record(options.seeds[i], runner.simulator(), out, act_ms);
    track.fill(&e);
    std::lock_guard<std::mutex> lock(mutex);
    summary.episodes[i] = e;
    if (trace.is_open()) trace << lines;
    if (on_episode) on_episode(e);
  });
  if (trace.is_open() && !trace.flush()) throw std::runtime_error("cannot write the trace " + options.trace_path);
  return summary;
}

std::vector<tinyvla::EpisodeFrames> collect_dagger(const PolicyFactory& make_policy, const DaggerOptions& options,
                                                   const std::string& tag, ClosedLoopSummary* summary,
                                                   const std::function<void(const ClosedLoopEpisode&)>& on_episode) {
  const ClosedLoopOptions& o = options.rollout;
  std::vector<tinyvla::EpisodeFrames> frames(o.seeds.size());
  if (summary) summary->episodes.assign(o.seeds.size(), {});
  std::mutex mutex;
  Pool pool(o);
  pool.run(make_policy, [&](std::size_t i, loop::EpisodeRunner& runner, policy::Policy& policy) {
    loop::PolicySource actor(policy);
    loop::ExpertSource expert(labelling_expert(o));
    loop::RunOptions ro;
    ro.max_steps = o.max_steps;
    ro.labeller = &expert;
    tinyvla::EpisodeFrames ep;
    ep.name = "dagger-" + tag + "-seed-" + std::to_string(o.seeds[i]);
    ep.train = true;
    cv::Mat3b small;
    double act_ms = 0;
    GripperTrack track;
    const auto out = runner.run(episode_config(o, o.seeds[i]), actor, ro, [&](const loop::StepRecord& r) {
      act_ms += r.act_ms;
      track.update(runner.simulator(), r);
      if (!r.has_action) return;
      if (ep.instruction.empty()) ep.instruction = o.anchors ? loop::kAnchorInstruction : loop::kNoAnchorInstruction;
      tinyvla::downsample_frame(r.marked, options.image_size, &small);
      ep.images.push_back(small.clone());
      if (options.depth) {
        if (r.obs.frame.depth_m.empty()) throw std::runtime_error("DAgger: no depth rendered for a depth network");
        ep.depth.emplace_back();
        tinyvla::downsample_depth(r.obs.frame.depth_m, options.image_size, &ep.depth.back());
      }
      if (options.fovea.size > 0) {
        const cv::Point origin = tinyvla::fovea_origin(r.obs.camera, r.obs.T_world_tcp.translation(),
                                                       options.fovea.size, options.fovea.margin);
        ep.fovea_origin.push_back(origin);
        ep.fovea.emplace_back();
        tinyvla::cut_window(r.marked, origin, options.fovea.size + 2 * options.fovea.margin, &ep.fovea.back());
      }
      if (options.fovea.mark_size > 0) {
        const cv::Point origin = tinyvla::mark_window_origin(r.obs.camera, r.marked, r.obs.T_world_tcp.translation(),
                                                             options.fovea.mark_size, options.fovea.margin);
        ep.mark_window_origin.push_back(origin);
        ep.mark_window.emplace_back();
        tinyvla::cut_window(r.marked, origin, options.fovea.mark_size + 2 * options.fovea.margin, &ep.mark_window.back());
      }
      ep.proprio.push_back(tinyvla::proprio_features(r.obs.T_world_tcp, r.obs.gripper_opening, r.stage));
      ep.labels.push_back(r.label);
      ep.stages.push_back(r.stage);
      tinyvla::KeypointTargets targets = tinyvla::no_keypoint_targets();
      for (const auto& m : r.masks.masks())
        if (m.kind() == v1::GRASP || m.kind() == v1::PLACE)
          tinyvla::set_mark(&targets, m.kind() == v1::GRASP, m.centre_u(), m.centre_v(),
                            static_cast<int>(m.pixel_count()), r.marked.cols, r.marked.rows);
      tinyvla::set_tcp(&targets, r.obs.camera, r.obs.T_world_tcp.translation());
      ep.keypoint_targets.push_back(targets);
    });
    ClosedLoopEpisode e = episode_record(o.seeds[i], runner.simulator(), out, act_ms);
    track.fill(&e);
    std::lock_guard<std::mutex> lock(mutex);
    frames[i] = std::move(ep);
    if (summary) summary->episodes[i] = e;
    if (on_episode) on_episode(e);
  });
  return frames;
}

}  // namespace spacevla::experiments
