// The marking step as the closed loop runs it, and where its time goes. One expert episode of the
// demo (mug by the handle, seed 3, orbiting camera, 320x240) on the real Simulator; every step marked
// through the EpisodeRunner's AnchorMarker over loopback gRPC (the demo and collect with --server). Then, in the same run,
// the same requests again:
//   loop        RenderMasks timed inside the episode: the simulator (MuJoCo + llvmpipe's render
//               threads) ran on the same two cores just before each call;
//   replay      the recorded requests back to back over the same channel, nothing in between;
//   in_process  the recorded requests straight into AnchorEngine::RenderMasks (no gRPC, no copies
//               over the socket): what the masks themselves cost.
// loop / replay is the price of sharing the cores with the simulator; replay / in_process is gRPC's.
// Prints JSON.
#include <chrono>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "spacevla/loop/anchor_marker.hpp"
#include "spacevla/loop/episode_runner.hpp"
#include "bench_scene.hpp"
#include "bench_server.hpp"

using namespace spacevla;
using namespace spacevla::bench;
namespace sb = spacevla::sim_backend;

int main(int argc, char** argv) {
  const int width = argc > 2 ? std::atoi(argv[1]) : 320, height = argc > 2 ? std::atoi(argv[2]) : 240;
  LoopbackAnchorServer loopback("spacevla_bench_loop_marks.db");
  anchor_server::AnchorEngine& engine = loopback.engine();
  loop::AnchorClient& client = loopback.client();
  using Stub = v1::AnchorService::Stub;

  sb::SimOptions sim_options;
  sim_options.assets_dir = SPACEVLA_ASSETS_DIR;
  sb::Simulator sim(sim_options);
  sb::EpisodeConfig episode;
  episode.seed = 3;
  episode.object = "mug";
  episode.affordance = "handle";
  episode.camera_motion = sb::CameraMotion::kOrbit;
  episode.width = width;
  episode.height = height;
  loop::AnchorMarker marker(client, "bench_loop");

  struct Recorded {
    v1::RenderMasksRequest request;
    bool post_grasp;
  };
  std::vector<Recorded> recorded;
  std::vector<double> loop_us, step_us;
  auto last = std::chrono::steady_clock::now();
  loop::ExpertSource expert;
  loop::RunOptions run;
  run.max_steps = 400;
  run.keep_marker_scene = true;  // replayed below
  loop::EpisodeRunner runner(sim, &marker);
  runner.run(episode, expert, run, [&](const loop::StepRecord& r) {
    const auto now = std::chrono::steady_clock::now();
    // act + simulate + render between two marks
    if (r.step_index > 0) step_us.push_back(std::chrono::duration<double, std::micro>(now - last).count() - 1e3 * r.mark_ms);
    loop_us.push_back(1e3 * r.mark_ms);
    recorded.push_back({marker.last_request(), r.stage == policy::TaskStage::kPostGrasp});
    last = std::chrono::steady_clock::now();
  });

  // Replay in the same order, with the scene's stage as it was (stage changes untimed).
  auto replay = [&](const std::function<void(const v1::RenderMasksRequest&)>& call) {
    std::vector<double> us;
    bool post = false;
    auto set_stage = [&](bool post_grasp) {
      v1::SetStageRequest stage;
      stage.set_scene_id(marker.scene_id());
      stage.set_stage(post_grasp ? v1::POST_GRASP : v1::PRE_GRASP);
      client.call<v1::SetStageRequest, v1::Scene>("SetStage", &Stub::SetStage, stage);
      post = post_grasp;
    };
    set_stage(false);
    for (const Recorded& r : recorded) {
      if (r.post_grasp != post) set_stage(r.post_grasp);
      const auto t0 = std::chrono::steady_clock::now();
      call(r.request);
      us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    }
    std::sort(us.begin(), us.end());
    return us;
  };
  auto over_grpc = [&](const v1::RenderMasksRequest& req) {
    client.call<v1::RenderMasksRequest, v1::RenderMasksResponse>("RenderMasks", &Stub::RenderMasks, req);
  };
  v1::RenderMasksResponse direct;
  auto in_process = [&](const v1::RenderMasksRequest& req) {
    direct.Clear();
    if (!engine.RenderMasks(req, &direct).ok()) throw std::runtime_error("in-process RenderMasks failed");
  };
  replay(over_grpc);  // warm-up pass
  const std::vector<double> replay_us = replay(over_grpc);
  const std::vector<double> direct_us = replay(in_process);
  std::sort(loop_us.begin(), loop_us.end());
  std::sort(step_us.begin(), step_us.end());

  const double loop_med = percentile(loop_us, 0.5), replay_med = percentile(replay_us, 0.5),
               direct_med = percentile(direct_us, 0.5);
  std::cout << nlohmann::json{
                   {"benchmark", "loop_marks"},
                   {"episode", "mug handle, seed 3, orbit camera, expert"},
                   {"image", std::to_string(width) + "x" + std::to_string(height) + " RAW_RGB8 in and out, DECAL"},
                   {"steps", recorded.size()},
                   {"loop_render_masks_median_us", loop_med},
                   {"loop_render_masks_p90_us", percentile(loop_us, 0.9)},
                   {"replay_render_masks_median_us", replay_med},
                   {"replay_render_masks_p90_us", percentile(replay_us, 0.9)},
                   {"in_process_render_masks_median_us", direct_med},
                   {"loop_step_median_us", percentile(step_us, 0.5)},
                   {"loop_vs_replay", loop_med / replay_med},
                   {"replay_vs_in_process", replay_med / direct_med}}
                   .dump(2)
            << std::endl;
  return 0;
}
