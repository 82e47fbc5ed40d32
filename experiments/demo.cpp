#include "demo.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "episode_json.hpp"
#include "spacevla/loop/anchor_client.hpp"
#include "spacevla/loop/anchor_marker.hpp"
#include "spacevla/loop/episode_runner.hpp"
#include "spacevla/anchor_server/service.hpp"
#include "spacevla/xr_client/scripted.hpp"
#include "spacevla/projection/image_io.hpp"
#include "spacevla/projection/pose.hpp"
#include "spacevla/sim_backend/expert.hpp"
#include "spacevla/sim_backend/renderer.hpp"
#include "spacevla/sim_backend/simulator.hpp"
#include "spacevla/sim_backend/tabletop.hpp"
#include "spacevla/wire/convert.hpp"

namespace spacevla::experiments {

namespace fs = std::filesystem;
namespace pj = spacevla::projection;
namespace sb = spacevla::sim_backend;
using json = nlohmann::json;
using Stub = v1::AnchorService::Stub;
using Clock = std::chrono::steady_clock;
using loop::AnchorClient;
using loop::AnchorMarker;
using loop::RpcError;

namespace {

constexpr double kControlHz = 10.0;      // the simulator's control rate: the video's frame rate
constexpr int kTileWidth = 320;          // contact-sheet tiles are scaled to this width
constexpr int kCaptionPx = 22;           // caption strip under each tile
constexpr int kSheetColumns = 4;
// The orbiting camera: closer than the simulator's default orbit (0.75 m out, 0.70 m up, a 45 deg
// swing either side of the front camera every 20 s), so the 2 cm grasp decal is larger in the frame,
// and slower, so the ~15 s episode swings out to one side and back once.
constexpr double kOrbitRadiusM = 0.55;
constexpr double kOrbitHeightM = 0.55;
constexpr double kOrbitPeriodS = 30.0;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// The demo's cameras: the Simulator's, less "scripted" (it needs a path file).
sb::CameraMotion parse_camera(const std::string& camera) {
  if (camera == "scripted") throw std::invalid_argument("--camera: 'scripted' is not offered by the demo");
  try {
    return sb::parse_camera_motion(camera);
  } catch (const std::invalid_argument&) {
    throw std::invalid_argument("--camera: '" + camera + "' is not orbit, jitter or static");
  }
}

void validate(const DemoOptions& o) {
  loop::parse_mask_mode(o.mode);
  loop::parse_hidden_policy(o.hidden);
  parse_camera(o.camera);
  if (o.width < 16 || o.height < 16 || o.width > 1920 || o.height > 1920) {
    throw std::invalid_argument("--size: width and height must be in [16, 1920]");
  }
  if (o.max_steps < 1 || o.max_steps > 999) throw std::invalid_argument("--max-steps: must be in [1, 999]");
  if (o.tiles < 1 || o.tiles > 48) throw std::invalid_argument("--tiles: must be in [1, 48]");
  if (o.sheet_steps.size() > 48) throw std::invalid_argument("--sheet-steps: at most 48 steps");
  for (int step : o.sheet_steps) {
    if (step < 0) throw std::invalid_argument("--sheet-steps: " + std::to_string(step) + " is not a step (>= 0)");
  }
  if (!(o.alpha > 0 && o.alpha <= 1)) throw std::invalid_argument("--alpha: must be in (0, 1]");
  if (!(o.expert_step_m >= 0.005 && o.expert_step_m <= 0.04)) {
    throw std::invalid_argument("--expert-step: must be in [0.005, 0.04] m");
  }
}

void delete_scene(AnchorClient& client, const std::string& scene_id) {
  v1::DeleteSceneRequest del;
  del.set_scene_id(scene_id);
  try {
    client.call<v1::DeleteSceneRequest, v1::DeleteSceneResponse>("DeleteScene", &Stub::DeleteScene, del);
  } catch (const RpcError& e) {
    if (e.code != grpc::StatusCode::NOT_FOUND) throw;
  }
}

pj::Vector3d vec(const v1::Vec3& v) { return {v.x(), v.y(), v.z()}; }
json vec_json(const pj::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

std::string fmt_vec(const pj::Vector3d& v) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(3) << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return s.str();
}

// An anchor authored by ray, next to the episode's explicit one.
struct RayAuthored {
  v1::Anchor anchor;
  pj::Vector3d p_expected;
  double deviation_m = 0;
};

// The XR user's way of authoring, through the XR client on the simulated headset (a generated trace,
// written beside the outputs): in a scene holding the same table and object at the episode's start
// pose, the controller points a ray in along -approach from 25 cm out at the affordance and selects
// (grasp anchor), then straight down onto the place spot and selects (place anchor). The scene is
// deleted again: the episode's own scene carries the runner's (explicit, object-relative) anchors.
// The headset shows the scene (an OpenGL session on the EGL binding): the user stands at the table's
// -y side, looking at the object; what it showed at the two selects is written to `out` as
// headset_grasp_select.png and headset_place_select.png (left eye | right eye), named in *headset_views.
std::pair<RayAuthored, RayAuthored> author_by_ray(AnchorClient& client, const std::string& address,
                                                  const std::string& token, const std::string& scene_id,
                                                  const sb::EpisodeInfo& episode, const pj::Isometry3d& T_world_object,
                                                  const fs::path& out, std::vector<std::string>* headset_views) {
  delete_scene(client, scene_id);
  const v1::CreateSceneRequest create = loop::tabletop_scene_request(scene_id, episode.object, T_world_object);
  client.call<v1::CreateSceneRequest, v1::Scene>("CreateScene", &Stub::CreateScene, create);

  const pj::Isometry3d T_world_grasp = T_world_object * episode.T_object_grasp;
  const pj::Vector3d p_grasp = T_world_grasp.translation();
  const pj::Vector3d approach = T_world_grasp.linear().col(2);
  const pj::Vector3d p_place(episode.anchors.p_world_place.x(), episode.anchors.p_world_place.y(), sb::kTableTopZ);
  // Straight at the affordance point (a mesh vertex: the ray scene's watertight traversal must not let
  // the ray slip between the triangles there), then down onto the spot.
  const std::vector<xr_client::ScriptedRay> rays{{p_grasp + 0.25 * approach, -approach},
                                                 {p_place + pj::Vector3d(0, 0, 0.6), pj::Vector3d(0, 0, -1)}};
  xr_client::AppOptions xr;
  xr.link.address = address;
  xr.link.token = token;
  xr.link.scene_id = scene_id;
  xr.author = "demo (xr)";
  xr.radius_m = episode.anchors.grasp_radius_m;
  xr.place_radius_m = episode.anchors.place_radius_m;
  xr.quiet = true;
  xr_client::ScriptedHeadset headset;
  const pj::Vector3d look_at = 0.5 * (p_grasp + p_place);
  headset.head_world = pj::Vector3d(look_at.x(), look_at.y() - 0.55, 0.75);
  headset.look_at_world = look_at;
  headset.eye_px = 480;
  fs::remove_all(out / "headset");
  // The headset view renders with MuJoCo in an EGL context: only where this process renders with EGL
  // already. A process on OSMesa must never map libEGL (docs/DESIGN.md §8): it authors headless.
  if (sb::libegl_is_loaded()) {
    headset.capture_dir = (out / "headset").string();
  } else {
    std::cout << "  (the simulator renders with OSMesa here: the XR authoring runs headless, no headset views)\n";
  }
  std::ostringstream xr_out;
  const xr_client::RunResult run =
      xr_client::run_scripted_selection(xr, rays, (out / "headset_trace.txt").string(), xr_out, std::cerr, headset);
  delete_scene(client, scene_id);
  if (run.exit_code != 0 || run.anchors.size() != 2) {
    throw std::runtime_error("XR authoring on the simulated headset made " + std::to_string(run.anchors.size()) +
                             " anchors (exit " + std::to_string(run.exit_code) + "), expected 2");
  }
  // The two select frames, under names a person finds (captures.jsonl stays beside them).
  std::vector<fs::path> shots;
  if (!headset.capture_dir.empty()) {
    for (const auto& e : fs::directory_iterator(headset.capture_dir)) {
      if (e.path().extension() == ".png") shots.push_back(e.path());
    }
  }
  std::sort(shots.begin(), shots.end());
  const char* names[] = {"headset_grasp_select.png", "headset_place_select.png"};
  headset_views->clear();
  for (size_t i = 0; i < shots.size() && i < 2; ++i) {
    fs::rename(shots[i], out / names[i]);
    headset_views->push_back(names[i]);
  }
  RayAuthored grasp, place;
  grasp.anchor = run.anchors[0];
  grasp.p_expected = p_grasp;
  place.anchor = run.anchors[1];
  place.p_expected = p_place;

  for (RayAuthored* a : {&grasp, &place}) a->deviation_m = (vec(a->anchor.p_world()) - a->p_expected).norm();
  return {grasp, place};
}

// One frame kept for the contact sheet: the tile (scaled, uncaptioned) and what its caption says.
struct TileSource {
  cv::Mat3b image;
  int step = 0;
  bool post_grasp = false;
  std::string phase;
  int hidden_px = 0;  // drawn anchors' hidden pixels (ghosted by default)
};

cv::Mat3b captioned(const TileSource& t) {
  cv::Mat3b tile(t.image.rows + kCaptionPx, t.image.cols, cv::Vec3b(32, 32, 32));
  t.image.copyTo(tile(cv::Rect(0, 0, t.image.cols, t.image.rows)));
  const int baseline = tile.rows - 7;
  const double font = 0.45;
  const std::string step = "step " + std::to_string(t.step);
  cv::putText(tile, step, cv::Point(6, baseline), cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(235, 235, 235), 1,
              cv::LINE_AA);
  // The stage in its anchor's colour (RGB): green while the grasp anchor is drawn, blue after.
  const std::string stage = t.post_grasp ? "post-grasp" : "pre-grasp";
  const cv::Scalar stage_rgb = t.post_grasp ? cv::Scalar(110, 160, 255) : cv::Scalar(90, 220, 90);
  int x = 6 + cv::getTextSize(step, cv::FONT_HERSHEY_SIMPLEX, font, 1, nullptr).width + 12;
  cv::putText(tile, stage, cv::Point(x, baseline), cv::FONT_HERSHEY_SIMPLEX, font, stage_rgb, 1, cv::LINE_AA);
  x += cv::getTextSize(stage, cv::FONT_HERSHEY_SIMPLEX, font, 1, nullptr).width + 12;
  cv::putText(tile, t.phase, cv::Point(x, baseline), cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(200, 200, 200), 1,
              cv::LINE_AA);
  if (t.hidden_px > 0) {  // part of a mark is behind something (the arm, the object): say so
    x += cv::getTextSize(t.phase, cv::FONT_HERSHEY_SIMPLEX, font, 1, nullptr).width + 12;
    cv::putText(tile, std::to_string(t.hidden_px) + " hidden", cv::Point(x, baseline), cv::FONT_HERSHEY_SIMPLEX,
                font, cv::Scalar(240, 210, 90), 1, cv::LINE_AA);
  }
  return tile;
}

// `count` indices spread evenly over [0, n), the one nearest the first post-grasp frame moved onto it
// so the sheet shows the grasp anchor's retirement.
std::vector<int> pick_tiles(int n, int count, int first_post_grasp) {
  count = std::min(count, n);
  std::vector<int> picks;
  for (int i = 0; i < count; ++i) {
    picks.push_back(count == 1 ? 0 : static_cast<int>(std::lround(static_cast<double>(i) * (n - 1) / (count - 1))));
  }
  if (first_post_grasp >= 0 && count >= 3 &&
      std::find(picks.begin(), picks.end(), first_post_grasp) == picks.end()) {
    size_t best = 1;  // never the first or the last frame
    for (size_t i = 1; i + 1 < picks.size(); ++i) {
      if (std::abs(picks[i] - first_post_grasp) < std::abs(picks[best] - first_post_grasp)) best = i;
    }
    picks[best] = first_post_grasp;
    std::sort(picks.begin(), picks.end());
  }
  return picks;
}

cv::Mat3b sheet_with_title(const cv::Mat3b& grid, const std::string& title, bool ok) {
  constexpr int kTitlePx = 30;
  cv::Mat3b sheet(grid.rows + kTitlePx, grid.cols, cv::Vec3b(24, 24, 24));
  grid.copyTo(sheet(cv::Rect(0, kTitlePx, grid.cols, grid.rows)));
  cv::putText(sheet, title, cv::Point(8, 21), cv::FONT_HERSHEY_SIMPLEX, 0.55,
              ok ? cv::Scalar(235, 235, 235) : cv::Scalar(255, 90, 90), 1, cv::LINE_AA);
  return sheet;
}

}  // namespace

int run_demo(const DemoOptions& options) {
  validate(options);
  const auto t_start = Clock::now();
  fs::create_directories(options.out_dir);
  const fs::path out(options.out_dir);
  for (const auto& entry : fs::directory_iterator(out)) {
    if (entry.path().filename().string().rfind("frame_", 0) == 0) fs::remove(entry.path());  // stale frames
  }

  // 1. The anchor server: in-process on a free loopback port, unless one was named.
  std::unique_ptr<anchor_server::AnchorEngine> engine;
  std::unique_ptr<anchor_server::AnchorServer> server;
  std::string address = options.server;
  if (address.empty()) {
    anchor_server::EngineOptions engine_options;
    engine_options.db_path = (out / "anchors.db").string();
    engine_options.assets_dir = options.assets_dir;
    for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(engine_options.db_path + suffix);  // a fresh demo
    engine = std::make_unique<anchor_server::AnchorEngine>(engine_options);
    anchor_server::ServerConfig config;
    config.listen_address = "127.0.0.1:0";
    server = std::make_unique<anchor_server::AnchorServer>(*engine, config);
    address = "127.0.0.1:" + std::to_string(server->port());
    std::cout << "anchor server listening on " << address << " (db " << engine_options.db_path << ")\n";
  } else {
    std::cout << "anchor server " << address << "\n";
  }
  // The marking talks to our own server in process (no loopback transport: bench/bench_loop_marks);
  // the XR authoring and a --server go over gRPC.
  const std::unique_ptr<AnchorClient> client_owner =
      engine ? std::make_unique<AnchorClient>(*engine) : std::make_unique<AnchorClient>(address, options.token);
  AnchorClient& client = *client_owner;

  // 2. The simulator and the episode.
  sb::SimOptions sim_options;
  if (!options.assets_dir.empty()) sim_options.assets_dir = options.assets_dir;
  sim_options.orbit_radius_m = kOrbitRadiusM;
  sim_options.orbit_height_m = kOrbitHeightM;
  sim_options.orbit_period_s = kOrbitPeriodS;
  sim_options.rules.time_limit_s = sb::time_limit_for_steps(options.max_steps);
  sb::Simulator sim(sim_options);
  sb::EpisodeConfig config;
  config.seed = options.seed;
  config.object = options.object;
  config.affordance = options.affordance;
  config.camera_motion = parse_camera(options.camera);
  config.width = options.width;
  config.height = options.height;
  config.want_depth = true;  // sent with RenderMasks: the arm hides the marks behind it
  sb::ExpertConfig expert;
  expert.max_step_m = options.expert_step_m;
  loop::MarkerOptions marker_options;
  marker_options.mode = loop::parse_mask_mode(options.mode);
  marker_options.alpha = options.alpha;
  marker_options.hidden = loop::parse_hidden_policy(options.hidden);
  AnchorMarker marker(client, "demo", marker_options);

  // 3. Outputs written per step.
  const std::string video_path = (out / "demo.avi").string();
  pj::VideoWriterRgb video(video_path, options.width, options.height, kControlHz);
  const double tile_scale = static_cast<double>(kTileWidth) / options.width;
  std::vector<TileSource> frames_for_sheet;
  json frame_rows = json::array();
  double render_ms_total = 0, render_ms_max = 0, step_ms_total = 0;
  int rendered = 0, first_post_grasp = -1;
  std::pair<RayAuthored, RayAuthored> authored;
  std::vector<std::string> headset_views;
  auto t_step = Clock::now();

  // The episode runner marks every observation (timed per step: mark_ms), the expert acts on it.
  // Before the first mark the same two anchors are authored in XR against the episode's start state.
  loop::RunOptions run;
  run.max_steps = options.max_steps;
  run.keep_marker_scene = true;  // `spacevla anchors list --scene demo` after a demo on a --server
  run.on_begin = [&](const sb::Simulator& s) {
    const sb::EpisodeInfo& episode = s.episode();
    std::cout << "episode: seed " << episode.seed << ", " << episode.object << " '" << episode.affordance << "', "
              << options.camera << " camera, " << options.width << "x" << options.height << ", mode "
              << options.mode << "; expert step " << options.expert_step_m << " m\n";
    authored = author_by_ray(client, address, options.token, "demo_authoring", episode, s.observation().T_world_object, out,
                             &headset_views);
    if (!headset_views.empty()) {
      std::cout << "  headset view at the two selects (left eye | right eye):";
      for (const std::string& v : headset_views) std::cout << " " << (out / v).string();
      std::cout << "\n";
    }
    for (const auto* a : {&authored.first, &authored.second}) {
      const v1::Anchor& explicit_anchor =
          a->anchor.kind() == v1::GRASP ? marker.grasp_anchor() : marker.place_anchor();
      std::cout << "  " << v1::AnchorKind_Name(a->anchor.kind()) << " anchor " << explicit_anchor.anchor_id()
                << " on '" << explicit_anchor.parent_object_id() << "' at " << fmt_vec(vec(explicit_anchor.p_world()))
                << " r=" << explicit_anchor.radius_m() << " m; authored in XR (simulated headset) onto '"
                << a->anchor.parent_object_id() << "': " << std::fixed << std::setprecision(1)
                << 1000 * a->deviation_m << " mm away\n"
                << std::defaultfloat;
      if (a->deviation_m > kRayAuthoringToleranceM) {
        throw std::runtime_error("ray-cast authoring of the " + v1::AnchorKind_Name(a->anchor.kind()) +
                                 " anchor landed " + std::to_string(1000 * a->deviation_m) + " mm from the episode's (" +
                                 fmt_vec(vec(a->anchor.p_world())) + " vs " + fmt_vec(a->p_expected) + ")");
      }
    }
    t_step = Clock::now();
  };
  loop::ExpertSource expert_source(expert);
  loop::EpisodeRunner runner(sim, &marker);
  const loop::EpisodeOutcome result = runner.run(config, expert_source, run, [&](const loop::StepRecord& r) {
    const int k = r.obs.step_index;
    // act + simulate + render since the last record (0 for the reset's observation), without the marking
    const double step_ms = k > 0 ? std::max(0.0, ms_since(t_step) - r.mark_ms) : 0.0;
    if (k > 0) step_ms_total += step_ms;
    const double render_ms = r.mark_ms;
    render_ms_total += render_ms;
    render_ms_max = std::max(render_ms_max, render_ms);
    ++rendered;
    const v1::RenderMasksResponse& masks = r.masks;
    const cv::Mat3b& marked = r.marked;
    const bool post_grasp = r.stage == policy::TaskStage::kPostGrasp;
    if (post_grasp && first_post_grasp < 0) first_post_grasp = k;

    char name[32];
    std::snprintf(name, sizeof name, "frame_%03d.png", k);
    pj::write_png_rgb((out / name).string(), marked);
    video.write(marked);
    TileSource tile{cv::Mat3b(), k, post_grasp, r.actor_phase};
    for (const v1::AnchorMask& m : masks.masks()) tile.hidden_px += static_cast<int>(m.hidden_pixel_count());
    cv::resize(marked, tile.image, cv::Size(), tile_scale, tile_scale, tile_scale < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
    frames_for_sheet.push_back(std::move(tile));

    json row = {{"step", k},
                {"time_s", r.obs.time_s},
                {"stage", v1::TaskStage_Name(masks.stage())},
                {"expert_phase", r.actor_phase},
                {"gripper_opening", r.obs.gripper_opening},
                {"object_z_m", r.obs.T_world_object.translation().z()},
                {"render_masks_ms", render_ms}};
    std::ostringstream line;
    line << std::fixed << std::setprecision(2) << "step " << std::setw(3) << k << "  " << std::setw(10) << std::left
         << r.actor_phase << std::right << (post_grasp ? " post-grasp" : " pre-grasp ") << "  act+sim+render " << std::setw(6)
         << step_ms << " ms  masks " << std::setw(5) << render_ms << " ms";
    for (const v1::AnchorMask& m : masks.masks()) {
      const std::string kind = m.kind() == v1::GRASP ? "grasp" : "place";
      line << "  " << kind << " " << std::setw(5) << m.pixel_count() << "+" << std::setw(4) << std::left
           << m.hidden_pixel_count() << std::right << " hidden px vis " << m.visible_fraction()
           << (m.occluded() ? " (occl)" : "");
      row[kind] = mask_json(m);
    }
    if (!options.quiet) std::cout << line.str() << std::endl;
    frame_rows.push_back(std::move(row));
    t_step = Clock::now();
  });
  if (result.failed()) {
    video.close();
    throw std::runtime_error(std::string("demo episode ended with ") + loop::to_string(result.reason) + ": " +
                             result.message);
  }
  video.close();

  const sb::TaskEvents& ev = result.events;
  const bool ok = ev.grasp_success && ev.place_success;
  const int n = static_cast<int>(frames_for_sheet.size());

  // 4. The contact sheet: tiles spread over the episode, captioned with step, stage and expert phase.
  std::vector<cv::Mat3b> tiles;
  std::vector<int> picks = pick_tiles(n, options.tiles, first_post_grasp);
  if (!options.sheet_steps.empty()) {
    picks.clear();
    for (int step : options.sheet_steps) {
      if (step >= 0 && step < n) picks.push_back(step);  // steps past the episode's end are left out
    }
    if (picks.empty()) picks = pick_tiles(n, options.tiles, first_post_grasp);
  }
  for (int i : picks) tiles.push_back(captioned(frames_for_sheet[i]));
  std::ostringstream title;
  const sb::EpisodeInfo& episode = sim.episode();
  title << "SpaceVLA demo: " << episode.object << " " << episode.affordance << ", seed " << episode.seed << ", "
        << options.camera << " camera, " << options.mode << " masks - " << result.steps << " steps: "
        << (ok ? "grasp + place success" : "TASK FAILED");
  const std::string sheet_path = (out / "contact_sheet.png").string();
  const cv::Mat3b sheet =
      sheet_with_title(pj::contact_sheet(tiles, std::min<int>(kSheetColumns, static_cast<int>(tiles.size()))),
                       title.str(), ok);
  pj::write_png_rgb(sheet_path, sheet);

  // 5. summary.json
  const double wall_s = ms_since(t_start) / 1000;
  json anchors = json::object();
  for (const auto* a : {&authored.first, &authored.second}) {
    const bool grasp = a->anchor.kind() == v1::GRASP;
    const v1::Anchor& e = grasp ? marker.grasp_anchor() : marker.place_anchor();
    anchors[grasp ? "grasp" : "place"] = {{"anchor_id", e.anchor_id()},
                                          {"parent_object_id", e.parent_object_id()},
                                          {"p_world", vec_json(vec(e.p_world()))},
                                          {"radius_m", e.radius_m()},
                                          {"ray_authored_p_world", vec_json(vec(a->anchor.p_world()))},
                                          {"ray_authored_parent_object_id", a->anchor.parent_object_id()},
                                          {"ray_authoring_deviation_m", a->deviation_m}};
  }
  json summary = {
      {"episode",
       {{"seed", episode.seed},
        {"object", episode.object},
        {"affordance", episode.affordance},
        {"camera", options.camera},
        {"width", options.width},
        {"height", options.height},
        {"mode", options.mode},
        {"alpha", options.alpha},
        {"max_steps", options.max_steps},
        {"expert_step_m", options.expert_step_m},
        {"control_hz", kControlHz}}},
      {"anchors", anchors},
      {"outcome",
       {{"success", ok},
        {"steps", result.steps},
        {"frames", n},
        {"last_expert_phase", result.last_phase},
        {"first_post_grasp_step", first_post_grasp},
        {"events", events_json(ev)}}},
      {"timing",
       {{"wall_s", wall_s},
        {"mean_render_masks_ms", rendered ? render_ms_total / rendered : 0.0},
        {"max_render_masks_ms", render_ms_max},
        {"mean_expert_sim_render_ms", result.steps ? step_ms_total / result.steps : 0.0}}},
      {"files",
       {{"frames", "frame_%03d.png"},
        {"video", "demo.avi"},
        {"video_fourcc", "MJPG"},
        {"video_frames", video.frames_written()},
        {"video_fps", kControlHz},
        {"contact_sheet", "contact_sheet.png"},
        {"headset_views", headset_views},
        {"contact_sheet_tiles", tiles.size()},
        {"contact_sheet_size", {sheet.cols, sheet.rows}}}},
      {"frames", frame_rows}};
  std::ofstream(out / "summary.json") << summary.dump(2) << "\n";

  std::cout << std::fixed << std::setprecision(3) << "outcome: grasp " << (ev.grasp_success ? "success" : "FAILED")
            << " (grasp point " << 1000 * ev.grasp_distance_m << " mm from the anchor centre), place "
            << (ev.place_success ? "success" : "FAILED") << " (object centre " << 1000 * ev.place_distance_m
            << " mm from the place anchor) after " << result.steps << " steps, last phase " << result.last_phase << "\n"
            << std::setprecision(2) << "wrote " << n << " frames, " << video_path << " (" << video.frames_written()
            << " frames, MJPG, " << kControlHz << " fps), " << sheet_path << " and summary.json in " << wall_s
            << " s; mean RenderMasks " << (rendered ? render_ms_total / rendered : 0.0) << " ms\n";
  if (!ok) {
    std::cerr << "spacevla demo: the expert failed the demo episode (seed " << episode.seed << ", " << episode.object
              << " '" << episode.affordance << "'): grasp_done=" << ev.grasp_done
              << " grasp_success=" << ev.grasp_success << " placed=" << ev.placed
              << " place_success=" << ev.place_success << " dropped=" << ev.dropped << " timed_out=" << ev.timed_out
              << ", " << result.steps << " of at most " << options.max_steps << " steps"
              << (ev.done ? "" : " (step limit reached)") << ", last phase " << result.last_phase << "; the outputs in "
              << options.out_dir << " show the failed episode\n";
    return kDemoExitTaskFailed;
  }
  return 0;
}

}  // namespace spacevla::experiments
