// Control steps per second of the simulator (one 10 Hz action = 50 physics substeps + a 224x224 RGB
// render), against the same control steps without rendering in the same run, and the render cost with
// and without shadows as a ratio. One core. Prints JSON.
#include <iostream>
#include <nlohmann/json.hpp>

#include "bench_scene.hpp"
#include "spacevla/sim_backend/simulator.hpp"

using namespace spacevla;
using namespace spacevla::bench;

int main(int argc, char** argv) {
  const int steps = argc > 1 ? std::max(10, std::atoi(argv[1])) : 200;
  sim_backend::SimOptions options;
  options.assets_dir = SPACEVLA_ASSETS_DIR;
  sim_backend::Simulator sim(options);
  sim_backend::EpisodeConfig config;
  config.seed = 1;
  config.object = "mug";
  sim.reset(config);
  // A gentle back-and-forth so the arm really moves (IK, contacts) without leaving its workspace.
  int k = 0;
  auto action = [&k] {
    const double s = (k++ / 20) % 2 ? -0.005 : 0.005;
    return std::array<double, 7>{s, 0, 0, 0, 0, 0, 1};
  };
  const auto with_render_us = time_us(steps, [&] { sim.step(action()); });

  // The same control steps on a twin scene, no rendering: the physics + IK floor.
  sim_backend::MjModelPtr model = sim_backend::load_tabletop(sim.episode().spec);
  sim_backend::MjDataPtr data(mj_makeData(model.get()));
  sim_backend::reset_to_home(model.get(), data.get(), sim_backend::kTabletopReadyQ);
  sim_backend::CartesianController controller(model.get(), data.get());
  controller.reset();
  k = 0;
  const auto control_us = time_us(steps, [&] { controller.step(action()); });

  // Render cost alone, shadows off vs on.
  sim_backend::RendererOptions ro;
  ro.shadows = false;
  ro.multisamples = 0;  // as the Simulator renders
  sim_backend::Renderer renderer(model.get(), ro);
  sim_backend::Frame frame;
  const auto camera = sim_backend::RenderCamera::model_camera(sim.indices().front_camera);
  renderer.render(data.get(), camera, &frame);
  const auto plain_us = time_us(steps, [&] { renderer.render(data.get(), camera, &frame); });
  // The tabletop's lights cast no shadows (the Simulator renders without them): let them, for the
  // price of shadows in this scene.
  for (int i = 0; i < model->nlight; ++i) model->light_castshadow[i] = 1;
  renderer.set_shadows(true);
  renderer.render(data.get(), camera, &frame);
  const auto shadow_us = time_us(steps, [&] { renderer.render(data.get(), camera, &frame); });
  for (int i = 0; i < model->nlight; ++i) model->light_castshadow[i] = 0;

  // Where the time could come from: multisampling (MuJoCo's offscreen default is 4x) and the noslip
  // pass that keeps friction grasps from creeping.
  nlohmann::json msaa = nlohmann::json::object();
  for (int samples : {0, 2, 4}) {
    sim_backend::RendererOptions mo;
    mo.shadows = false;
    mo.multisamples = samples;
    sim_backend::Renderer r(model.get(), mo);
    r.render(data.get(), camera, &frame);
    msaa[std::to_string(samples)] = percentile(time_us(steps, [&] { r.render(data.get(), camera, &frame); }), 0.5);
  }
  nlohmann::json noslip = nlohmann::json::object();
  for (int iterations : {0, 5}) {
    sim_backend::MjDataPtr d2(mj_makeData(model.get()));
    sim_backend::reset_to_home(model.get(), d2.get(), sim_backend::kTabletopReadyQ);
    model->opt.noslip_iterations = iterations;
    sim_backend::CartesianController c2(model.get(), d2.get());
    c2.reset();
    k = 0;
    noslip[std::to_string(iterations)] = percentile(time_us(steps, [&] { c2.step(action()); }), 0.5);
  }

  const double step_med = percentile(with_render_us, 0.5), control_med = percentile(control_us, 0.5);
  std::cout << nlohmann::json{{"benchmark", "sim_control_steps"},
                              {"image", "224x224 RGB, no shadows, no MSAA (the Simulator's defaults)"},
                              {"baseline", "the same control steps without rendering"},
                              {"steps", steps},
                              {"gl_renderer", renderer.gl_renderer()},
                              {"step_with_render_median_us", step_med},
                              {"steps_per_s", 1e6 / step_med},
                              {"control_only_median_us", control_med},
                              {"render_share", 1.0 - control_med / step_med},
                              {"render_224_no_shadows_median_us", percentile(plain_us, 0.5)},
                              {"render_224_shadows_median_us", percentile(shadow_us, 0.5)},
                              {"shadow_cost_ratio", percentile(shadow_us, 0.5) / percentile(plain_us, 0.5)},
                              {"render_224_median_us_by_msaa_samples", msaa},
                              {"control_median_us_by_noslip_iterations", noslip},
                              {"target_steps_per_s", 50}}
                   .dump(2)
            << std::endl;
  return 0;
}
