#include "demo.hpp"

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "anchor_client.hpp"
#include "spacevla/anchor_server/service.hpp"
#include "spacevla/projection/asset_catalog.hpp"
#include "spacevla/projection/image_io.hpp"
#include "spacevla/projection/preview.hpp"
#include "spacevla/projection/ray_scene.hpp"
#include "spacevla/wire/convert.hpp"

namespace spacevla::experiments {

namespace fs = std::filesystem;
namespace pj = spacevla::projection;

namespace {

struct DemoObject {
  const char* id;
  const char* asset;
  pj::Vector3d position;  // world, metres
  double yaw_rad;
  cv::Vec3b rgb;          // preview colour (never green or blue: those are the anchors')
};

// The tabletop: table top at world z = 0, its centre 0.40 m in front of the robot base.
const DemoObject kObjects[] = {
    {"table", "table", {0.40, 0.00, 0.0}, 0.0, {164, 124, 84}},
    {"mug", "mug", {0.42, 0.08, 0.0}, 50.0 * M_PI / 180.0, {226, 214, 190}},
    {"pot", "pot", {0.24, -0.13, 0.0}, 20.0 * M_PI / 180.0, {140, 140, 150}},
};

pj::Isometry3d pose_of(const DemoObject& o) {
  return pj::make_pose(o.position, pj::Quaterniond(Eigen::AngleAxisd(o.yaw_rad, pj::Vector3d::UnitZ())));
}

v1::ObjectState object_state(const DemoObject& o) {
  v1::ObjectState s;
  s.set_object_id(o.id);
  wire::to_proto(pose_of(o), s.mutable_t_world_object());
  return s;
}

// The orbiting camera for frame i of n: circles the table centre, bobbing up and down.
pj::Camera orbit_camera(int i, int n, int width, int height) {
  const pj::Vector3d centre(0.36, -0.02, 0.05);
  const double theta = 2.0 * M_PI * i / n - M_PI / 2;
  const double radius = 0.52;
  const pj::Vector3d eye = centre + pj::Vector3d(radius * std::cos(theta), radius * std::sin(theta),
                                                 0.36 + 0.08 * std::sin(2.0 * theta));
  pj::Camera camera;
  const double f = 0.8 * width;
  camera.intrinsics = pj::Intrinsics{width, height, f, f, 0.5 * width - 0.5, 0.5 * height - 0.5};
  camera.T_world_cam = pj::look_at(eye, centre);
  return camera;
}

v1::MaskMode parse_mode(const std::string& mode) {
  if (mode == "decal") return v1::DECAL;
  if (mode == "disk") return v1::DISK;
  if (mode == "fixed") return v1::FIXED;
  throw std::invalid_argument("--mode: '" + mode + "' is not decal, disk or fixed");
}

}  // namespace

int run_demo(const DemoOptions& options) {
  const v1::MaskMode mode = parse_mode(options.mode);
  if (options.frames < 1 || options.frames > 720) throw std::invalid_argument("--frames: must be in [1, 720]");
  if (options.width < 16 || options.height < 16 || options.width > 4096 || options.height > 4096) {
    throw std::invalid_argument("--size: width and height must be in [16, 4096]");
  }
  fs::create_directories(options.out_dir);
  for (const auto& entry : fs::directory_iterator(options.out_dir)) {
    if (entry.path().filename().string().rfind("frame_", 0) == 0) fs::remove(entry.path());  // stale frames
  }

  // 1. The anchor server: in-process on a free loopback port, unless one was named.
  std::unique_ptr<anchor_server::AnchorEngine> engine;
  std::unique_ptr<anchor_server::AnchorServer> server;
  std::string address = options.server;
  if (address.empty()) {
    anchor_server::EngineOptions engine_options;
    engine_options.db_path = (fs::path(options.out_dir) / "anchors.db").string();
    engine_options.assets_dir = options.assets_dir;
    for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(engine_options.db_path + suffix);  // a fresh demo
    engine = std::make_unique<anchor_server::AnchorEngine>(engine_options);
    anchor_server::ServerConfig config;
    config.listen_address = "127.0.0.1:0";
    server = std::make_unique<anchor_server::AnchorServer>(*engine, config);
    address = "127.0.0.1:" + std::to_string(server->port());
    std::cout << "anchor server listening on " << address << " (db " << engine_options.db_path << ")\n";
  }
  AnchorClient client(address, options.token);
  using Stub = v1::AnchorService::Stub;

  // 2. The scene, registered by asset name.
  const std::string scene_id = "demo";
  {
    v1::DeleteSceneRequest del;
    del.set_scene_id(scene_id);
    try {
      client.call<v1::DeleteSceneRequest, v1::DeleteSceneResponse>("DeleteScene", &Stub::DeleteScene, del);
    } catch (const RpcError& e) {
      if (e.code != grpc::StatusCode::NOT_FOUND) throw;
    }
  }
  v1::CreateSceneRequest create_scene;
  create_scene.set_scene_id(scene_id);
  for (const DemoObject& o : kObjects) {
    v1::SceneObject* so = create_scene.add_objects();
    so->set_object_id(o.id);
    so->set_asset(o.asset);
    wire::to_proto(pose_of(o), so->mutable_t_world_object());
  }
  client.call<v1::CreateSceneRequest, v1::Scene>("CreateScene", &Stub::CreateScene, create_scene);
  std::cout << "scene '" << scene_id << "': table, mug, pot\n";

  // 3. Anchors by ray-casting from scripted rays: at the mug handle, and straight down onto the table.
  const pj::AssetCatalog catalog(options.assets_dir);
  const pj::GraspAffordance& handle = catalog.object("mug").grasp("handle");
  const pj::Isometry3d T_world_mug = pose_of(kObjects[1]);
  const pj::Vector3d handle_world = T_world_mug * handle.p_object;
  const pj::Vector3d approach_world = T_world_mug.linear() * handle.approach_object;
  v1::CreateAnchorRequest grasp_req;
  grasp_req.set_scene_id(scene_id);
  grasp_req.set_kind(v1::GRASP);
  grasp_req.set_radius_m(options.grasp_radius_m);
  grasp_req.set_author("demo");
  wire::to_proto(pj::Vector3d(handle_world + 0.25 * approach_world), grasp_req.mutable_ray()->mutable_origin_world());
  wire::to_proto(pj::Vector3d(-approach_world), grasp_req.mutable_ray()->mutable_direction_world());
  const v1::Anchor grasp = client.call<v1::CreateAnchorRequest, v1::Anchor>("CreateAnchor", &Stub::CreateAnchor, grasp_req);

  v1::CreateAnchorRequest place_req;
  place_req.set_scene_id(scene_id);
  place_req.set_kind(v1::PLACE);
  place_req.set_radius_m(options.place_radius_m);
  place_req.set_author("demo");
  wire::to_proto(pj::Vector3d(0.52, -0.16, 0.6), place_req.mutable_ray()->mutable_origin_world());
  wire::to_proto(pj::Vector3d(0, 0, -1), place_req.mutable_ray()->mutable_direction_world());
  const v1::Anchor place = client.call<v1::CreateAnchorRequest, v1::Anchor>("CreateAnchor", &Stub::CreateAnchor, place_req);
  auto describe = [](const v1::Anchor& a) {
    std::ostringstream s;
    s << std::fixed << std::setprecision(3) << v1::AnchorKind_Name(a.kind()) << " anchor " << a.anchor_id() << " on '"
      << (a.parent_object_id().empty() ? "world" : a.parent_object_id()) << "' at world (" << a.p_world().x() << ", "
      << a.p_world().y() << ", " << a.p_world().z() << ") r=" << a.radius_m() << " m";
    return s.str();
  };
  std::cout << describe(grasp) << "\n" << describe(place) << "\n";

  // 4. The base frames: a shaded ray-cast preview of the same scene (until the simulator renders).
  pj::MeshCache meshes;
  pj::RayScene preview_scene;
  std::vector<cv::Vec3b> colours;
  for (const DemoObject& o : kObjects) {
    preview_scene.add_object(o.id, meshes.from_file(catalog.object(o.asset).mesh_path, 1.0), pose_of(o));
    colours.push_back(o.rgb);
  }
  preview_scene.commit();

  // 5. The orbit: per frame, masks re-projected for the new camera and composited by the server.
  nlohmann::json summary = nlohmann::json::array();
  std::vector<cv::Mat3b> tiles;
  const int retire_at = options.frames >= 3 ? (2 * options.frames) / 3 : options.frames;
  cv::Mat3b base;
  double rpc_ms_total = 0;
  std::cout << "rendering " << options.frames << " frames " << options.width << "x" << options.height << ", mode "
            << options.mode << " -> " << options.out_dir << "\n";
  for (int i = 0; i < options.frames; ++i) {
    if (i == retire_at) {
      v1::SetStageRequest stage;
      stage.set_scene_id(scene_id);
      stage.set_stage(v1::POST_GRASP);
      client.call<v1::SetStageRequest, v1::Scene>("SetStage", &Stub::SetStage, stage);
      std::cout << "stage POST_GRASP: grasp anchor retired, only the place anchor is drawn\n";
    }
    const pj::Camera camera = orbit_camera(i, options.frames, options.width, options.height);
    pj::render_preview(preview_scene, camera, colours, &base);

    v1::RenderMasksRequest req;
    req.set_scene_id(scene_id);
    wire::to_proto(camera, req.mutable_camera());
    for (const DemoObject& o : kObjects) *req.add_object_poses() = object_state(o);
    req.set_mode(mode);
    req.mutable_overlay()->set_alpha(options.alpha);
    v1::Image* rgb = req.mutable_rgb();
    rgb->set_width(static_cast<uint32_t>(options.width));
    rgb->set_height(static_cast<uint32_t>(options.height));
    rgb->set_encoding(v1::Image::RAW_RGB8);
    rgb->set_data(reinterpret_cast<const char*>(base.data), base.total() * 3);
    const auto t0 = std::chrono::steady_clock::now();
    const v1::RenderMasksResponse resp =
        client.call<v1::RenderMasksRequest, v1::RenderMasksResponse>("RenderMasks", &Stub::RenderMasks, req);
    const double rpc_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    rpc_ms_total += rpc_ms;

    cv::Mat3b frame(options.height, options.width);
    std::memcpy(frame.data, resp.composited().data().data(), frame.total() * 3);
    char name[32];
    std::snprintf(name, sizeof name, "frame_%03d.png", i);
    pj::write_png_rgb((fs::path(options.out_dir) / name).string(), frame);

    nlohmann::json row = {{"frame", i}, {"stage", v1::TaskStage_Name(resp.stage())}, {"rpc_ms", rpc_ms}};
    std::ostringstream line;
    line << std::fixed << std::setprecision(2) << "frame " << std::setw(3) << i << "  rpc " << std::setw(6) << rpc_ms
         << " ms";
    for (const v1::AnchorMask& m : resp.masks()) {
      const std::string kind = m.kind() == v1::GRASP ? "grasp" : "place";
      line << "  " << kind << ": " << std::setw(5) << m.pixel_count() << " px vis " << m.visible_fraction()
           << (m.occluded() ? " (centre occluded)" : "");
      row[kind] = {{"pixel_count", m.pixel_count()},
                   {"visible_fraction", m.visible_fraction()},
                   {"occluded", m.occluded()},
                   {"centre_px", {m.centre_u(), m.centre_v()}},
                   {"bbox", {m.bbox().x(), m.bbox().y(), m.bbox().width(), m.bbox().height()}}};
    }
    std::cout << line.str() << std::endl;
    summary.push_back(row);
    cv::Mat3b tile;
    const double scale = 240.0 / std::max(options.width, options.height);
    cv::resize(frame, tile, cv::Size(), scale, scale, cv::INTER_AREA);
    // Caption: frame index and stage, so the sheet reads without the log.
    const std::string caption = "#" + std::to_string(i) + (resp.stage() == v1::POST_GRASP ? "  post-grasp" : "  pre-grasp");
    cv::putText(tile, caption, cv::Point(6, 16), cv::FONT_HERSHEY_SIMPLEX, 0.42, cv::Scalar(20, 20, 20), 1, cv::LINE_AA);
    tiles.push_back(tile);
  }

  const std::string sheet_path = (fs::path(options.out_dir) / "contact_sheet.png").string();
  pj::write_png_rgb(sheet_path, pj::contact_sheet(tiles, std::min(6, options.frames)));
  std::ofstream(fs::path(options.out_dir) / "summary.json")
      << nlohmann::json{{"mode", options.mode},
                        {"width", options.width},
                        {"height", options.height},
                        {"grasp_anchor", grasp.anchor_id()},
                        {"place_anchor", place.anchor_id()},
                        {"frames", summary}}
             .dump(2)
      << "\n";
  std::cout << "wrote " << options.frames << " frames, " << sheet_path << " and summary.json; mean RenderMasks "
            << std::fixed << std::setprecision(2) << rpc_ms_total / options.frames << " ms\n";
  return 0;
}

}  // namespace spacevla::experiments
