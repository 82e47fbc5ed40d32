// The episode runner (loop/episode_runner.hpp) on the real Simulator (MuJoCo, friction grasps) with the
// real anchor engine in process (and real gRPC on loopback where a transport is the point):
//   * the order observe -> mark -> act: the actor is handed this step's composited frame (the anchor
//     server's own output for this observation, green grasp pixels from step 0) and the POST_GRASP
//     stage from the observation where the grasp is done;
//   * failures end the episode with their reason and text and the runner is reusable: a throwing actor,
//     a policy past its deadline (in process and over gRPC), an anchor server that is not there, a
//     scene that vanished mid-episode;
//   * the expert succeeds through it; DART noise changes the executed actions, not the labels, and is
//     reproducible per seed;
//   * a labeller labels every step of another actor's episode (DAgger): hold executed, expert labels.
#include "spacevla/loop/episode_runner.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "spacevla/anchor_server/engine.hpp"
#include "spacevla/loop/action_source.hpp"
#include "spacevla/loop/anchor_client.hpp"
#include "spacevla/loop/anchor_marker.hpp"
#include "spacevla/policy/hold_policy.hpp"
#include "spacevla/policy/policy_service.hpp"
#include "spacevla/policy/remote_policy.hpp"
#include "spacevla/sim_backend/simulator.hpp"

namespace {

namespace loop = spacevla::loop;
namespace sb = spacevla::sim_backend;
namespace pol = spacevla::policy;
namespace v1 = spacevla::v1;
using pol::TaskStage;

sb::Simulator& simulator() {
  static sb::Simulator sim = [] {
    sb::SimOptions options;
    options.assets_dir = SPACEVLA_ASSETS_DIR;
    return sb::Simulator(options);
  }();
  return sim;
}

spacevla::anchor_server::AnchorEngine& engine() {
  static spacevla::anchor_server::AnchorEngine e = [] {
    spacevla::anchor_server::EngineOptions o;
    o.db_path = ":memory:";
    o.assets_dir = SPACEVLA_ASSETS_DIR;
    return spacevla::anchor_server::AnchorEngine(o);
  }();
  return e;
}

// The demo's episode (mug by its handle: the grasp mark in view from the start) at a small size.
// "rim" for the tests that need no particular grasp: a top-down grasp spares the side grasp's
// rehearsal at the first act() (seconds of CPU).
sb::EpisodeConfig mug_episode(int width = 160, int height = 120, const char* affordance = "handle") {
  sb::EpisodeConfig c;
  c.seed = 3;
  c.object = "mug";
  c.affordance = affordance;
  c.camera_motion = sb::CameraMotion::kOrbit;
  c.width = width;
  c.height = height;
  return c;
}

int scene_count() {
  v1::ListScenesResponse scenes;
  EXPECT_TRUE(engine().ListScenes(v1::ListScenesRequest(), &scenes).ok());
  return scenes.scenes_size();
}

// The expert, recording what each act() was handed.
class RecordingExpert final : public loop::ActionSource {
 public:
  struct Seen {
    cv::Mat3b marked;  // a copy
    TaskStage stage;
    int step_index;
    bool grasp_done;
    std::string episode_id, instruction;
  };
  void begin(const sb::Simulator& sim) override {
    seen.clear();
    expert_.begin(sim);
  }
  pol::Action act(const loop::StepContext& ctx) override {
    seen.push_back({ctx.marked.clone(), ctx.stage, ctx.step_index, ctx.obs.events.grasp_done, ctx.episode_id,
                    ctx.instruction});
    return expert_.act(ctx);
  }
  std::string name() const override { return "recording expert"; }
  const char* phase() const override { return expert_.phase(); }
  std::vector<Seen> seen;

 private:
  loop::ExpertSource expert_;
};

TEST(EpisodeRunner, ActorSeesThisStepsMarkedFrameAndTheStageFromTheGraspOn) {
  loop::AnchorClient client(engine());
  loop::AnchorMarker marker(client, "runner_order");
  loop::EpisodeRunner runner(simulator(), &marker);
  RecordingExpert actor;
  std::vector<std::string> composited;  // the server's composited frame per step
  std::vector<int> grasp_pixels;        // the grasp mask's drawn pixels (visible + hidden) per step
  std::vector<bool> response_post_grasp;
  cv::Mat3b raw0;  // the rendered frame of step 0
  const loop::EpisodeOutcome out = runner.run(mug_episode(), actor, loop::RunOptions{}, [&](const loop::StepRecord& r) {
    if (r.step_index == 0) raw0 = r.obs.frame.rgb.clone();
    composited.push_back(r.masks.composited().data());
    int grasp = 0;
    for (const v1::AnchorMask& m : r.masks.masks()) {
      if (m.kind() == v1::GRASP) grasp += static_cast<int>(m.pixel_count() + m.hidden_pixel_count());
    }
    grasp_pixels.push_back(grasp);
    response_post_grasp.push_back(r.masks.stage() == v1::POST_GRASP);
    EXPECT_EQ(r.stage, loop::stage_of(r.obs.events)) << "step " << r.step_index;
  });
  ASSERT_EQ(out.reason, loop::EndReason::kTaskDone) << out.message;
  EXPECT_TRUE(out.clean_success());
  ASSERT_EQ(static_cast<int>(actor.seen.size()), out.steps);
  ASSERT_EQ(composited.size(), actor.seen.size() + 1);  // + the final observation, not acted on
  EXPECT_EQ(scene_count(), 0) << "the marker's scene outlived the episode";

  int first_post = -1;
  for (size_t k = 0; k < actor.seen.size(); ++k) {
    const RecordingExpert::Seen& s = actor.seen[k];
    ASSERT_EQ(s.step_index, static_cast<int>(k));
    // The frame the actor got is byte for byte the server's composite of THIS observation.
    ASSERT_EQ(s.marked.total() * 3, composited[k].size());
    ASSERT_EQ(std::memcmp(s.marked.data, composited[k].data(), composited[k].size()), 0) << "step " << k;
    EXPECT_EQ(s.stage, s.grasp_done ? TaskStage::kPostGrasp : TaskStage::kPreGrasp) << "step " << k;
    EXPECT_EQ(response_post_grasp[k], s.stage == TaskStage::kPostGrasp) << "step " << k;
    if (s.stage == TaskStage::kPostGrasp) {
      EXPECT_EQ(grasp_pixels[k], 0) << "step " << k << ": the grasp anchor is retired after the grasp";
      if (first_post < 0) first_post = static_cast<int>(k);
    }
    EXPECT_EQ(s.episode_id, "seed-3");
    EXPECT_EQ(s.instruction, loop::kAnchorInstruction);
  }
  ASSERT_GT(first_post, 0) << "the grasp never completed";
  EXPECT_EQ(actor.seen[first_post - 1].stage, TaskStage::kPreGrasp);

  // Step 0, pre-grasp: the grasp mark is in the frame the actor acted on (green raised over the render).
  ASSERT_GT(grasp_pixels[0], 0);
  int greener = 0;
  for (int y = 0; y < raw0.rows; ++y) {
    for (int x = 0; x < raw0.cols; ++x) {
      const cv::Vec3b a = actor.seen[0].marked(y, x), b = raw0(y, x);
      greener += a[1] > b[1] && a[0] <= b[0] && a[2] <= b[2];  // green blended in: the grasp mark
    }
  }
  EXPECT_GE(greener, grasp_pixels[0] / 4) << "of " << grasp_pixels[0] << " grasp mask pixels";
}

class ThrowingSource final : public loop::ActionSource {
 public:
  explicit ThrowingSource(int at_step) : at_step_(at_step) {}
  pol::Action act(const loop::StepContext& ctx) override {
    if (ctx.step_index == at_step_) throw std::runtime_error("gripper controller fault");
    return pol::Action{0, 0, 0, 0, 0, 0, 1};
  }
  std::string name() const override { return "throwing"; }

 private:
  int at_step_;
};

TEST(EpisodeRunner, ThrowingActorEndsTheEpisodeAndTheNextRunWorks) {
  loop::AnchorClient client(engine());
  loop::AnchorMarker marker(client, "runner_throw");
  loop::EpisodeRunner runner(simulator(), &marker);
  ThrowingSource thrower(3);
  int records = 0;
  const loop::EpisodeOutcome bad =
      runner.run(mug_episode(64, 48, "rim"), thrower, loop::RunOptions{}, [&](const loop::StepRecord&) { ++records; });
  EXPECT_EQ(bad.reason, loop::EndReason::kActorError);
  EXPECT_TRUE(bad.failed());
  EXPECT_FALSE(bad.clean_success());
  EXPECT_NE(bad.message.find("throwing"), std::string::npos) << bad.message;
  EXPECT_NE(bad.message.find("step 3"), std::string::npos) << bad.message;
  EXPECT_NE(bad.message.find("gripper controller fault"), std::string::npos) << bad.message;
  EXPECT_FALSE(bad.policy_error.has_value());
  EXPECT_EQ(bad.steps, 3);
  EXPECT_EQ(records, 3);
  EXPECT_EQ(scene_count(), 0);

  loop::ExpertSource expert;
  const loop::EpisodeOutcome good = runner.run(mug_episode(64, 48, "rim"), expert, loop::RunOptions{});
  EXPECT_EQ(good.reason, loop::EndReason::kTaskDone) << good.message;
  EXPECT_TRUE(good.clean_success());
  EXPECT_EQ(scene_count(), 0);
}

TEST(EpisodeRunner, InvalidActionIsTheActorsError) {
  class NanSource final : public loop::ActionSource {
   public:
    pol::Action act(const loop::StepContext&) override { return {0, std::nan(""), 0, 0, 0, 0, 1}; }
    std::string name() const override { return "nan"; }
  } nan_source;
  loop::EpisodeRunner runner(simulator(), nullptr);
  const loop::EpisodeOutcome out = runner.run(mug_episode(32, 24, "rim"), nan_source, loop::RunOptions{});
  EXPECT_EQ(out.reason, loop::EndReason::kActorError);
  EXPECT_NE(out.message.find("action[1] = nan is not finite"), std::string::npos) << out.message;
  EXPECT_EQ(out.steps, 0);
}

// A model that never answers in time: waits out the caller's deadline, then says so, as a backend
// must (policy.hpp: the deadline bounds the whole call).
class TooSlowPolicy final : public pol::Policy {
 public:
  pol::PolicyOutput predict(const pol::PolicyInput& input, pol::Clock::time_point deadline) override {
    ++calls;
    last_deadline = deadline;
    std::this_thread::sleep_until(deadline);
    throw pol::PolicyError(pol::PolicyErrorCode::kDeadlineExceeded, "too-slow: no action before the deadline");
  }
  using Policy::predict;
  std::string name() const override { return "too-slow"; }
  int calls = 0;
  pol::Clock::time_point last_deadline{};
};

TEST(EpisodeRunner, PolicyPastItsDeadlineEndsTheEpisodeInProcessAndOverGrpc) {
  loop::RunOptions run;
  run.act_deadline = std::chrono::milliseconds(50);
  loop::EpisodeRunner runner(simulator(), nullptr);

  TooSlowPolicy slow;
  loop::PolicySource in_process(slow);
  const auto before = pol::Clock::now();
  const loop::EpisodeOutcome a = runner.run(mug_episode(32, 24, "rim"), in_process, run);
  EXPECT_EQ(a.reason, loop::EndReason::kActorError);
  ASSERT_TRUE(a.policy_error.has_value());
  EXPECT_EQ(*a.policy_error, pol::PolicyErrorCode::kDeadlineExceeded);
  EXPECT_NE(a.message.find("policy too-slow at step 0"), std::string::npos) << a.message;
  EXPECT_EQ(a.steps, 0);
  EXPECT_EQ(slow.calls, 1);
  // The deadline handed to predict is the runner's act_deadline from the call.
  EXPECT_GT(slow.last_deadline, before + std::chrono::milliseconds(50));
  EXPECT_LE(slow.last_deadline, pol::Clock::now());

  // The same model behind a real PolicyService on loopback, called through RemotePolicy.
  pol::PolicyServerConfig server_config;
  server_config.listen_address = "127.0.0.1:0";
  pol::PolicyServer server(slow, pol::PolicyServiceOptions{}, server_config);
  pol::RemotePolicyOptions remote_options;
  remote_options.target = "127.0.0.1:" + std::to_string(server.port());
  pol::RemotePolicy remote(remote_options);
  ASSERT_TRUE(remote.wait_connected(std::chrono::seconds(10)));
  loop::PolicySource over_grpc(remote);
  const loop::EpisodeOutcome b = runner.run(mug_episode(32, 24, "rim"), over_grpc, run);
  EXPECT_EQ(b.reason, loop::EndReason::kActorError);
  ASSERT_TRUE(b.policy_error.has_value());
  EXPECT_EQ(*b.policy_error, pol::PolicyErrorCode::kDeadlineExceeded) << b.message;
  EXPECT_NE(b.message.find("policy grpc at step 0"), std::string::npos) << b.message;
  server.Shutdown();

  // The runner is fine afterwards.
  loop::ExpertSource expert;
  run.max_steps = 5;
  EXPECT_EQ(runner.run(mug_episode(32, 24, "rim"), expert, run).reason, loop::EndReason::kStepLimit);
}

TEST(EpisodeRunner, AnchorServerNotThereIsAMarkErrorNotAHang) {
  loop::AnchorClient dead("127.0.0.1:1");  // nothing listens on port 1
  loop::AnchorMarker marker(dead, "runner_dead");
  loop::EpisodeRunner runner(simulator(), &marker);
  loop::ExpertSource expert;
  loop::RunOptions run;
  run.mark_deadline = std::chrono::milliseconds(200);
  int records = 0;
  const loop::EpisodeOutcome out =
      runner.run(mug_episode(32, 24, "rim"), expert, run, [&](const loop::StepRecord&) { ++records; });
  EXPECT_EQ(out.reason, loop::EndReason::kMarkError);
  EXPECT_TRUE(out.message.find("UNAVAILABLE") != std::string::npos ||
              out.message.find("DEADLINE_EXCEEDED") != std::string::npos)
      << out.message;
  EXPECT_EQ(records, 0);
  EXPECT_EQ(out.steps, 0);
}

TEST(EpisodeRunner, SceneDeletedMidEpisodeIsAMarkErrorAtThatStep) {
  loop::AnchorClient client(engine());
  loop::AnchorMarker marker(client, "runner_vanish");
  loop::EpisodeRunner runner(simulator(), &marker);
  loop::ExpertSource expert;
  const loop::EpisodeOutcome out = runner.run(mug_episode(64, 48, "rim"), expert, loop::RunOptions{}, [&](const loop::StepRecord& r) {
    if (r.step_index != 2) return;
    v1::DeleteSceneRequest del;
    del.set_scene_id("runner_vanish");
    v1::DeleteSceneResponse resp;
    ASSERT_TRUE(engine().DeleteScene(del, &resp).ok());
  });
  EXPECT_EQ(out.reason, loop::EndReason::kMarkError);
  EXPECT_NE(out.message.find("mark (step 3)"), std::string::npos) << out.message;
  EXPECT_NE(out.message.find("NOT_FOUND"), std::string::npos) << out.message;
  EXPECT_EQ(out.steps, 3);
  EXPECT_EQ(scene_count(), 0);
}

struct Rollout {
  loop::EpisodeOutcome outcome;
  std::vector<pol::Action> executed, labels;
};

// collect's DART expert: it re-plans from the measured state, at the demonstrations' step.
sb::ExpertConfig dart_expert() {
  sb::ExpertConfig e;
  e.plan_from_measured = true;
  e.max_step_m = 0.007;
  return e;
}

Rollout run_expert(const sb::EpisodeConfig& config, const loop::ExecutionNoise& noise, int max_steps = 300,
                   const sb::ExpertConfig& expert_config = {}) {
  loop::ExpertSource expert(expert_config);
  loop::RunOptions run;
  run.noise = noise;
  run.max_steps = max_steps;
  Rollout r;
  r.outcome = loop::EpisodeRunner(simulator(), nullptr).run(config, expert, run, [&](const loop::StepRecord& s) {
    if (!s.has_action) return;
    r.executed.push_back(s.executed);
    r.labels.push_back(s.label);
  });
  return r;
}

TEST(EpisodeRunner, ExpertSucceedsThroughTheRunner) {
  for (uint64_t seed : {1000u, 1002u, 1004u}) {
    sb::EpisodeConfig config;
    config.seed = seed;
    config.width = config.height = 16;
    const Rollout r = run_expert(config, {});
    SCOPED_TRACE("seed " + std::to_string(seed) + ": " + simulator().episode().object + " " +
                 simulator().episode().affordance);
    EXPECT_EQ(r.outcome.reason, loop::EndReason::kTaskDone) << r.outcome.message;
    EXPECT_TRUE(r.outcome.clean_success());
    EXPECT_TRUE(r.outcome.actions_executed_as_given());
    EXPECT_EQ(r.executed, r.labels);  // no noise, no labeller: the clean action is executed
    EXPECT_EQ(static_cast<int>(r.executed.size()), r.outcome.steps);
  }
}

TEST(EpisodeRunner, DartNoisePerturbsTheExecutedActionsReproduciblyAndKeepsTheLabels) {
  loop::ExecutionNoise noise;
  noise.translation_sigma_m = 0.002;
  noise.rotation_sigma_rad = 0.01;
  noise.seed = 7;
  const sb::EpisodeConfig seed = mug_episode(16, 16, "rim");
  const Rollout a = run_expert(seed, noise, 40), b = run_expert(seed, noise, 40);
  ASSERT_EQ(a.outcome.reason, loop::EndReason::kStepLimit) << a.outcome.message;
  ASSERT_EQ(a.executed.size(), 40u);
  EXPECT_EQ(a.executed, b.executed);  // reproducible per (noise seed, episode seed)
  EXPECT_EQ(a.labels, b.labels);
  const sb::CartesianControllerConfig limits = simulator().controller().config();
  double sum_sq = 0;
  int n = 0;
  for (size_t k = 0; k < a.executed.size(); ++k) {
    for (int i = 0; i < 6; ++i) {
      const double d = a.executed[k][i] - a.labels[k][i];
      EXPECT_NE(d, 0.0) << "step " << k << " component " << i;
      EXPECT_LE(std::abs(a.executed[k][i]), (i < 3 ? limits.max_translation_m : limits.max_rotation_rad) + 1e-12);
      if (i < 3) {
        sum_sq += d * d;
        ++n;
      }
    }
    EXPECT_EQ(a.executed[k][6], a.labels[k][6]) << "the gripper is never perturbed (step " << k << ")";
  }
  const double rms_m = std::sqrt(sum_sq / n);  // 120 draws of N(0, 2 mm): within 25 % of sigma
  EXPECT_GT(rms_m, 0.0015);
  EXPECT_LT(rms_m, 0.0025);

  // The labels are the expert's from the perturbed states: the first (before any noise) is the clean
  // episode's first action, later ones differ from the clean episode's.
  const Rollout clean = run_expert(seed, {}, 40);
  EXPECT_EQ(a.labels[0], clean.labels[0]);
  EXPECT_NE(a.labels, clean.labels);
  // Another noise seed: other noise.
  loop::ExecutionNoise other = noise;
  other.seed = 8;
  EXPECT_NE(run_expert(seed, other, 40).executed, a.executed);
}

// ExecutionNoise::executable_only: a step whose perturbed motion the controller would not execute as
// given (the clean one it would) runs clean. A mug handle's side grasp under collect's DART (seed
// 8489, noise seed 8480) loses its demonstration to a re-anchored and a speed-limited step in the
// tilt's turn without it; with it every step is executed as given, and exactly the withheld steps
// run clean. Measured with the tool horizontal (side_pitch_rad 0): pitched, this grasp stays within
// reach under that noise, so nothing would be withheld.
TEST(EpisodeRunner, ExecutableOnlyNoiseRunsCleanWhereTheNoiseWouldPushPastTheReach) {
  sb::ExpertConfig expert = dart_expert();
  expert.place_align_tol_m = 0.01;  // the shipped recipe's
  expert.side_pitch_rad = 0;
  loop::ExecutionNoise noise;
  noise.translation_sigma_m = 0.003;
  noise.rotation_sigma_rad = 0.02;
  noise.false_close_probability = 0.5;
  noise.seed = 8480;
  sb::EpisodeConfig config;
  config.seed = 8489;
  config.width = config.height = 16;
  const Rollout plain = run_expert(config, noise, 300, expert);
  ASSERT_EQ(simulator().episode().object + "/" + simulator().episode().affordance, "mug/handle");
  EXPECT_FALSE(plain.outcome.actions_executed_as_given());
  EXPECT_EQ(plain.outcome.noise_withheld_steps, 0);
  noise.executable_only = true;
  const Rollout only = run_expert(config, noise, 300, expert);
  EXPECT_TRUE(only.outcome.actions_executed_as_given())
      << only.outcome.reanchored_steps << " re-anchored, " << only.outcome.speed_limited_steps << " speed-limited";
  EXPECT_TRUE(only.outcome.clean_success());
  EXPECT_GT(only.outcome.noise_withheld_steps, 0);
  int clean_steps = 0;
  for (size_t k = 0; k < only.executed.size(); ++k) {
    bool clean = true;
    for (int i = 0; i < 6; ++i) clean = clean && only.executed[k][i] == only.labels[k][i];
    clean_steps += clean;
  }
  EXPECT_EQ(clean_steps, only.outcome.noise_withheld_steps) << "noise is withheld only where it is counted";
}

// DART for the gripper: one false close per episode, near the part before the grasp, executed for
// its steps while the labels stay the re-planning expert's ("open"); the expert reopens, grasps and
// places. Its draws are a stream of their own: the translation / rotation noise is unchanged.
TEST(EpisodeRunner, AFalseCloseIsExecutedNearThePartWhileTheExpertLabelsTheReopening) {
  const sb::ExpertConfig measured = dart_expert();
  loop::ExecutionNoise noise;
  noise.translation_sigma_m = 0.002;
  noise.rotation_sigma_rad = 0.01;
  noise.seed = 3;
  loop::ExecutionNoise with_close = noise;
  with_close.false_close_probability = 1;
  for (uint64_t seed : {1000u, 1003u, 1004u}) {
    sb::EpisodeConfig config;
    config.seed = seed;
    config.width = config.height = 16;
    struct Step {
      pol::Action executed, label;
      pol::TaskStage stage;
      double to_grasp_m, opening;
    };
    auto run = [&](const loop::ExecutionNoise& n) {
      loop::ExpertSource expert(measured);
      loop::RunOptions options;
      options.noise = n;
      std::vector<Step> steps;
      const loop::EpisodeOutcome out =
          loop::EpisodeRunner(simulator(), nullptr).run(config, expert, options, [&](const loop::StepRecord& r) {
            if (!r.has_action) return;
            const Eigen::Vector3d p_grasp = r.obs.T_world_object * simulator().episode().anchors.p_object_grasp;
            steps.push_back({r.executed, r.label, r.stage, (r.obs.T_world_tcp.translation() - p_grasp).norm(),
                             r.obs.gripper_opening});
          });
      return std::make_pair(out, steps);
    };
    const auto [out, steps] = run(with_close);
    SCOPED_TRACE("seed " + std::to_string(seed) + ": " + simulator().episode().object + " " +
                 simulator().episode().affordance);
    EXPECT_TRUE(out.clean_success()) << loop::to_string(out.reason) << " " << out.message << " disturbed "
                                     << out.disturbed_before_grasp << " placed " << out.events.place_success;
    // Exactly one run of false_close_steps executed-closed steps whose labels say open.
    std::vector<size_t> perturbed;
    for (size_t k = 0; k < steps.size(); ++k)
      if (steps[k].executed[6] != steps[k].label[6]) perturbed.push_back(k);
    ASSERT_EQ(perturbed.size(), static_cast<size_t>(with_close.false_close_steps));
    EXPECT_EQ(perturbed.back() - perturbed.front() + 1, perturbed.size()) << "one run of consecutive steps";
    const size_t first = perturbed.front();
    for (size_t k : perturbed) {
      EXPECT_EQ(steps[k].executed[6], 0.0);
      EXPECT_EQ(steps[k].label[6], 1.0);
      EXPECT_EQ(steps[k].stage, pol::TaskStage::kPreGrasp);
    }
    // It starts at the first step within the drawn distance (so inside [min, max], and not before).
    EXPECT_LE(steps[first].to_grasp_m, with_close.false_close_max_m + 1e-9);
    EXPECT_GE(steps[first].to_grasp_m, with_close.false_close_min_m - 0.01);  // a step moves <= ~1 cm
    for (size_t k = 0; k < first; ++k) EXPECT_GT(steps[k].to_grasp_m, with_close.false_close_min_m);
    // The gripper did close, and the labels reopen it before the grasp.
    double least_opening = 1;
    size_t reopened = 0;
    for (size_t k = first; k < steps.size() && steps[k].stage == pol::TaskStage::kPreGrasp; ++k) {
      least_opening = std::min(least_opening, steps[k].opening);
      if (least_opening < 0.6 && steps[k].opening >= measured.open_enough && reopened == 0) reopened = k;
    }
    EXPECT_LT(least_opening, 0.6);
    EXPECT_GT(reopened, perturbed.back()) << "reopened before the grasp";
    // The same translation / rotation noise samples as without the false close.
    const auto [plain_out, plain] = run(noise);
    const size_t n = std::min(plain.size(), steps.size());
    for (size_t k = 0; k < n; ++k)
      for (int i = 0; i < 6; ++i)
        ASSERT_NEAR(steps[k].executed[i] - steps[k].label[i], plain[k].executed[i] - plain[k].label[i], 1e-12)
            << "step " << k << " component " << i;
  }
}

// HoldPolicy, recording the inputs the PolicySource built for it.
class RecordingHold final : public pol::Policy {
 public:
  pol::PolicyOutput predict(const pol::PolicyInput& input, pol::Clock::time_point deadline) override {
    inputs.push_back(input);
    inputs.back().rgb_marked = input.rgb_marked.clone();
    return hold_.predict(input, deadline);
  }
  using Policy::predict;
  std::string name() const override { return "hold"; }
  std::vector<pol::PolicyInput> inputs;

 private:
  pol::HoldPolicy hold_;
};

TEST(EpisodeRunner, ExpertLabelsAHoldPolicysEpisode) {
  loop::AnchorClient client(engine());
  loop::AnchorMarker marker(client, "runner_dagger");
  loop::EpisodeRunner runner(simulator(), &marker);
  RecordingHold hold;
  loop::PolicySource actor(hold);
  loop::ExpertSource labeller;
  loop::RunOptions run;
  run.labeller = &labeller;
  run.max_steps = 12;
  std::vector<pol::Action> executed, labels;
  std::vector<std::string> labeller_phases;
  std::vector<std::string> marked_frames;
  std::vector<Eigen::Vector3d> tcp;
  const loop::EpisodeOutcome out = runner.run(mug_episode(64, 48, "rim"), actor, run, [&](const loop::StepRecord& r) {
    tcp.push_back(r.obs.T_world_tcp.translation());
    if (!r.has_action) return;
    executed.push_back(r.executed);
    labels.push_back(r.label);
    labeller_phases.push_back(r.labeller_phase);
    marked_frames.emplace_back(reinterpret_cast<const char*>(r.marked.data), r.marked.total() * 3);
    EXPECT_STREQ(r.actor_phase, "");
  });
  ASSERT_EQ(out.reason, loop::EndReason::kStepLimit) << out.message;
  ASSERT_EQ(executed.size(), 12u);
  const pol::Action hold_action{0, 0, 0, 0, 0, 0, pol::kGripperOpen};
  for (const pol::Action& a : executed) EXPECT_EQ(a, hold_action);
  EXPECT_LT((tcp.back() - tcp.front()).norm(), 0.005) << "holding, the tool stays where it is";

  // The labels are the expert's: from the same start state its first action is the one it takes
  // when it drives the episode itself, and it keeps asking to move (the tool never gets anywhere).
  loop::ExpertSource expert;
  loop::RunOptions solo;
  solo.max_steps = 1;
  pol::Action expert_first{};
  runner.run(mug_episode(64, 48, "rim"), expert, solo, [&](const loop::StepRecord& r) {
    if (r.has_action) expert_first = r.executed;
  });
  EXPECT_EQ(labels[0], expert_first);
  for (size_t k = 0; k < labels.size(); ++k) {
    const double motion = std::abs(labels[k][0]) + std::abs(labels[k][1]) + std::abs(labels[k][2]);
    EXPECT_GT(motion, 1e-4) << "step " << k;
    EXPECT_FALSE(labeller_phases[k].empty());
  }

  // What the policy was given: the marked frame, the measured state, the episode's identity.
  ASSERT_EQ(hold.inputs.size(), 12u);
  for (size_t k = 0; k < hold.inputs.size(); ++k) {
    const pol::PolicyInput& in = hold.inputs[k];
    EXPECT_EQ(in.step_index, static_cast<int>(k));
    EXPECT_EQ(in.episode_id, "seed-3");
    EXPECT_EQ(in.instruction, loop::kAnchorInstruction);
    EXPECT_EQ(in.stage, TaskStage::kPreGrasp);
    EXPECT_TRUE(in.depth_m.empty());
    ASSERT_TRUE(in.robot.has_value());
    EXPECT_TRUE(in.robot->T_world_tcp.translation().isApprox(tcp[k], 1e-12));
    EXPECT_EQ(in.robot->joint_positions_rad.size(), 6u);
    ASSERT_EQ(in.rgb_marked.total() * 3, marked_frames[k].size());
    EXPECT_EQ(std::memcmp(in.rgb_marked.data, marked_frames[k].data(), marked_frames[k].size()), 0);
  }
  EXPECT_EQ(scene_count(), 0);
}

TEST(EpisodeRunner, EndReasonNames) {
  EXPECT_STREQ(loop::to_string(loop::EndReason::kTaskDone), "task_done");
  EXPECT_STREQ(loop::to_string(loop::EndReason::kTimeLimit), "time_limit");
  EXPECT_STREQ(loop::to_string(loop::EndReason::kStepLimit), "step_limit");
  EXPECT_STREQ(loop::to_string(loop::EndReason::kActorError), "actor_error");
  EXPECT_STREQ(loop::to_string(loop::EndReason::kMarkError), "mark_error");
  EXPECT_STREQ(loop::to_string(loop::EndReason::kSimError), "sim_error");
}

}  // namespace
