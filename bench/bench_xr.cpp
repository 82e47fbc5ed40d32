// The XR client's per-frame cost at 90 Hz: xrLocateSpace of the aim pose + mapping into the world +
// the Raycast round trip to the anchor server (loopback), measured inside the real application loop
// driven by the simulated headset through the OpenXR loader, paced at 90 Hz by the headset. Baseline in
// the same run: the same rays as bare Raycast round trips at the same 90 Hz pace (no OpenXR).
// Then the OpenGL session at the headset's default per-eye size: the time per eye to render the view
// (MuJoCo) and hand it to the swapchain, against the same view rendered by SceneView alone (no OpenXR,
// no upload) in the same run. Prints JSON.
//   bench_xr [seconds=10] [render_frames=60]
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <thread>

#include "bench_scene.hpp"
#include "scene_view.hpp"
#include "spacevla/anchor_server/service.hpp"
#include "spacevla/xr_client/app.hpp"
#include "spacevla/xr_client/scripted.hpp"
#include "trace.hpp"

using namespace spacevla;
namespace xr = spacevla::xr_client;

namespace {

v1::SceneObject object(const std::string& id, double x) {
  v1::SceneObject o;
  o.set_object_id(id);
  o.set_asset(id);
  o.mutable_t_world_object()->mutable_translation()->set_x(x);
  o.mutable_t_world_object()->mutable_rotation()->set_qw(1.0);
  return o;
}

// Frame k's world ray: from the user's side, sweeping over the mug (and its handle) and the table.
void ray_at(int k, Eigen::Vector3d* origin, Eigen::Vector3d* dir) {
  *origin = Eigen::Vector3d(0.5, -0.5, 0.4);
  const double s = 0.5 + 0.5 * std::sin(2.0 * M_PI * k / 180.0);  // one sweep per 2 s
  const Eigen::Vector3d target = Eigen::Vector3d(0.0, -0.2, 0.0) + s * Eigen::Vector3d(0.3, 0.4, 0.06);
  *dir = (target - *origin).normalized();
}

}  // namespace

int main(int argc, char** argv) {
  const double seconds = argc > 1 ? std::max(1.0, std::atof(argv[1])) : 10.0;
  const int frames = static_cast<int>(seconds * 90.0);
  const auto tmp = std::filesystem::temp_directory_path() / "spacevla_bench_xr";
  std::filesystem::remove_all(tmp);
  std::filesystem::create_directories(tmp);

  anchor_server::EngineOptions eo;
  eo.db_path = (tmp / "anchors.db").string();
  eo.assets_dir = SPACEVLA_ASSETS_DIR;
  anchor_server::AnchorEngine engine(eo);
  anchor_server::ServerConfig config;
  config.listen_address = "127.0.0.1:0";
  anchor_server::AnchorServer server(engine, config);
  const std::string address = "127.0.0.1:" + std::to_string(server.port());
  {
    xr::LinkOptions lo;
    lo.address = address;
    auto stub = v1::AnchorService::NewStub(grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
    v1::CreateSceneRequest req;
    req.set_scene_id("bench");
    *req.add_objects() = object("table", 0.0);
    *req.add_objects() = object("mug", 0.1);
    *req.add_objects() = object("pot", -0.2);
    grpc::ClientContext ctx;
    v1::Scene scene;
    if (!stub->CreateScene(&ctx, req, &scene).ok()) {
      std::cerr << "bench_xr: CreateScene failed\n";
      return 1;
    }
  }

  // The trace: one sample per frame, never a select.
  xr::AppOptions options;
  options.link.address = address;
  options.link.scene_id = "bench";
  options.quiet = true;
  const Eigen::Isometry3d T_stage_world = options.T_world_stage.inverse();
  {
    std::ofstream trace(tmp / "trace.txt");
    for (int k = 0; k <= frames; ++k) {
      Eigen::Vector3d o, d;
      ray_at(k, &o, &d);
      sim_headset::TraceSample s;
      s.t_s = k / 90.0;
      s.T_stage_head.translation() = Eigen::Vector3d(0, 1.6, 0.4);
      s.T_stage_aim.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d(0, 0, -1), T_stage_world.linear() * d)
                                   .toRotationMatrix();
      s.T_stage_aim.translation() = T_stage_world * o;
      trace << sim_headset::format_trace_line(s) << "\n";
    }
  }
  ::setenv("XR_RUNTIME_JSON", SIM_HEADSET_MANIFEST, 1);
  ::setenv("SIM_HEADSET_TRACE", (tmp / "trace.txt").c_str(), 1);
  ::setenv("SIM_HEADSET_REALTIME", "1", 1);
  ::unsetenv("XR_ENABLE_API_LAYERS");  // measure the application as shipped, not the validation layer

  std::cerr << "bench_xr: " << frames << " frames at 90 Hz through the simulated headset..." << std::endl;
  std::vector<double> xr_us, locate_us;
  int hits = 0;
  xr_us.reserve(static_cast<size_t>(frames));
  const auto xr_t0 = std::chrono::steady_clock::now();
  int64_t xr_frames = 0;
  {
    xr::XrClientApp app(options);
    app.on_frame = [&](const xr::FrameReport& f) {
      if (f.raycast_done) {
        xr_us.push_back(f.locate_raycast_us);
        locate_us.push_back(f.locate_us);
      }
      hits += f.hit ? 1 : 0;
    };
    const xr::RunResult r = app.run();
    xr_frames = r.frames;
    if (r.exit_code != 0) {
      std::cerr << "bench_xr: the XR client failed (exit " << r.exit_code << ")\n";
      return 1;
    }
  }
  const double xr_wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - xr_t0).count();

  std::cerr << "bench_xr: baseline, the same rays as bare Raycast calls at 90 Hz..." << std::endl;
  std::vector<double> base_us;
  {
    xr::AnchorLink link(options.link);
    const auto period = std::chrono::nanoseconds(11'111'111);
    auto next = std::chrono::steady_clock::now();
    for (int k = 0; k < frames; ++k) {
      next += period;
      std::this_thread::sleep_until(next);
      Eigen::Vector3d o, d;
      ray_at(k, &o, &d);
      std::optional<xr::RayHit> hit;
      const auto t0 = std::chrono::steady_clock::now();
      if (!link.raycast(o, d, &hit).ok()) {
        std::cerr << "bench_xr: Raycast failed\n";
        return 1;
      }
      base_us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    }
  }
  std::sort(xr_us.begin(), xr_us.end());
  std::sort(locate_us.begin(), locate_us.end());
  std::sort(base_us.begin(), base_us.end());
  using bench::percentile;
  const double p99 = percentile(xr_us, 0.99);
  std::cout << nlohmann::json{{"benchmark", "xr_locate_raycast_90hz"},
                              {"frames", xr_frames},
                              {"frames_measured", xr_us.size()},
                              {"frames_hitting", hits},
                              {"achieved_hz", xr_frames / xr_wall_s},
                              {"xr_locate_raycast_median_us", percentile(xr_us, 0.5)},
                              {"xr_locate_raycast_p99_us", p99},
                              {"xr_locate_raycast_max_us", xr_us.empty() ? 0.0 : xr_us.back()},
                              {"xr_locate_only_median_us", percentile(locate_us, 0.5)},
                              {"xr_locate_only_p99_us", percentile(locate_us, 0.99)},
                              {"baseline_raycast_median_us", percentile(base_us, 0.5)},
                              {"baseline_raycast_p99_us", percentile(base_us, 0.99)},
                              {"ratio_median_vs_baseline", percentile(xr_us, 0.5) / percentile(base_us, 0.5)},
                              {"target_p99_us", 2000},
                              {"meets_target", p99 <= 2000.0}}
                   .dump(2)
            << std::endl;

  // ---- the headset view: OpenGL session (EGL binding), as fast as the application goes.
  const int render_frames = argc > 2 ? std::max(10, std::atoi(argv[2])) : 60;
  {
    std::ofstream trace(tmp / "trace_view.txt");
    for (int k = 0; k <= render_frames; ++k) {
      Eigen::Vector3d o, d;
      ray_at(k * 3, &o, &d);
      sim_headset::TraceSample s;
      s.t_s = k / 90.0;
      s.T_stage_head = xr::head_looking_at(options.T_world_stage, Eigen::Vector3d(0.1, -0.6, 0.85),
                                           Eigen::Vector3d(0.1, 0.0, 0.05));
      s.T_stage_aim.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d(0, 0, -1), T_stage_world.linear() * d)
                                   .toRotationMatrix();
      s.T_stage_aim.translation() = T_stage_world * o;
      trace << sim_headset::format_trace_line(s) << "\n";
    }
  }
  ::setenv("SIM_HEADSET_TRACE", (tmp / "trace_view.txt").c_str(), 1);
  ::unsetenv("SIM_HEADSET_REALTIME");
  ::unsetenv("SIM_HEADSET_EYE_SIZE");  // the headset's default per-eye size
  std::cerr << "bench_xr: " << render_frames << " frames of the OpenGL session (both eyes rendered)..." << std::endl;
  std::vector<double> eye_ms;
  int eye_px = 0;
  {
    xr::AppOptions view_options = options;
    view_options.graphics = "opengl";
    view_options.gl_binding = "egl";
    xr::XrClientApp app(view_options);
    app.on_frame = [&](const xr::FrameReport& f) {
      if (f.rendered) eye_ms.push_back(f.render_eyes_ms / 2.0);
    };
    const xr::RunResult r = app.run();
    if (r.exit_code != 0 || eye_ms.empty()) {
      std::cerr << "bench_xr: the OpenGL session failed (exit " << r.exit_code << ")\n";
      return 1;
    }
    for (const std::string& m : r.messages) {
      if (m.rfind("headset view: ", 0) == 0) eye_px = std::atoi(m.c_str() + 14);
    }
  }
  // Baseline: the same scene and eye camera through SceneView alone.
  std::vector<double> view_ms;
  {
    xr::AnchorLink link(options.link);
    v1::Scene scene;
    if (!link.get_scene(&scene).ok()) return 1;
    xr::SceneViewOptions vo;
    vo.assets_dir = SPACEVLA_ASSETS_DIR;
    vo.width = vo.height = eye_px;
    xr::SceneView view(scene, vo);
    const Eigen::Isometry3d T_stage_head = xr::head_looking_at(options.T_world_stage, Eigen::Vector3d(0.1, -0.6, 0.85),
                                                               Eigen::Vector3d(0.1, 0.0, 0.05));
    projection::Isometry3d T_world_eye;
    projection::Intrinsics K;
    xr::eye_camera(options.T_world_stage, T_stage_head, -0.785398, 0.785398, 0.785398, -0.785398, eye_px, eye_px,
                   &T_world_eye, &K);
    xr::ViewOverlay overlay;
    for (int k = 0; k < render_frames; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      view.render(T_world_eye, K, overlay);
      view_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
  }
  std::sort(eye_ms.begin(), eye_ms.end());
  std::sort(view_ms.begin(), view_ms.end());
  std::cout << nlohmann::json{{"benchmark", "xr_headset_view_per_eye"},
                              {"eye_px", eye_px},
                              {"frames", eye_ms.size()},
                              {"per_eye_median_ms", percentile(eye_ms, 0.5)},
                              {"per_eye_p99_ms", percentile(eye_ms, 0.99)},
                              {"baseline_scene_view_median_ms", percentile(view_ms, 0.5)},
                              {"ratio_median_vs_baseline", percentile(eye_ms, 0.5) / percentile(view_ms, 0.5)}}
                   .dump(2)
            << std::endl;
  std::filesystem::remove_all(tmp);
  return 0;
}
