// RenderMasks round trip over loopback gRPC with a 224x224 RAW_RGB8 overlay, against the same
// server's GetScene round trip (the loopback floor) in the same run. Prints JSON.
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "spacevla/loop/anchor_client.hpp"
#include "bench_scene.hpp"
#include "bench_server.hpp"
#include "spacevla/wire/convert.hpp"

using namespace spacevla;
using namespace spacevla::bench;

int main(int argc, char** argv) {
  const int iterations = argc > 1 ? std::max(10, std::atoi(argv[1])) : 2000;
  LoopbackAnchorServer loopback("spacevla_bench_render_masks.db");
  loop::AnchorClient& client = loopback.client();
  using Stub = v1::AnchorService::Stub;

  const pj::AssetCatalog catalog(SPACEVLA_ASSETS_DIR);
  const auto objects = bench_objects();
  v1::CreateSceneRequest scene;
  scene.set_scene_id("bench");
  for (const BenchObject& o : objects) {
    v1::SceneObject* so = scene.add_objects();
    so->set_object_id(o.id);
    so->set_asset(o.id);
    wire::to_proto(o.T_world_object, so->mutable_t_world_object());
  }
  client.call<v1::CreateSceneRequest, v1::Scene>("CreateScene", &Stub::CreateScene, scene);
  const auto anchors = bench_anchors(catalog, objects);
  for (size_t k = 0; k < anchors.size(); ++k) {
    v1::CreateAnchorRequest req;
    req.set_scene_id("bench");
    req.set_kind(k == 0 ? v1::GRASP : v1::PLACE);
    req.set_radius_m(anchors[k].radius_m);
    // Attached to the object under it, like an authored anchor.
    req.mutable_explicit_pose()->set_parent_object_id(k == 0 ? "mug" : "table");
    const pj::Isometry3d T_world_parent = objects[k == 0 ? 1 : 0].T_world_object;
    wire::to_proto(pj::Isometry3d(T_world_parent.inverse() * Eigen::Translation3d(anchors[k].p_world)),
                   req.mutable_explicit_pose()->mutable_t_parent_anchor());
    client.call<v1::CreateAnchorRequest, v1::Anchor>("CreateAnchor", &Stub::CreateAnchor, req);
  }

  v1::RenderMasksRequest req;
  req.set_scene_id("bench");
  wire::to_proto(bench_camera(224, 224), req.mutable_camera());
  for (const BenchObject& o : objects) {
    v1::ObjectState* s = req.add_object_poses();
    s->set_object_id(o.id);
    wire::to_proto(o.T_world_object, s->mutable_t_world_object());
  }
  v1::Image* rgb = req.mutable_rgb();
  rgb->set_width(224);
  rgb->set_height(224);
  rgb->set_encoding(v1::Image::RAW_RGB8);
  rgb->set_data(std::string(224 * 224 * 3, '\x80'));

  uint32_t on_pixels = 0;
  auto render = [&] {
    const auto resp = client.call<v1::RenderMasksRequest, v1::RenderMasksResponse>("RenderMasks", &Stub::RenderMasks, req);
    on_pixels = resp.masks(0).pixel_count() + resp.masks(1).pixel_count();
  };
  v1::GetSceneRequest get;
  get.set_scene_id("bench");
  auto floor = [&] { client.call<v1::GetSceneRequest, v1::Scene>("GetScene", &Stub::GetScene, get); };
  for (int i = 0; i < 50; ++i) {  // warm the channel and buffers
    render();
    floor();
  }
  const auto render_us = time_us(iterations, render);
  const auto floor_us = time_us(iterations, floor);
  const double med = percentile(render_us, 0.5), floor_med = percentile(floor_us, 0.5);
  std::cout << nlohmann::json{{"benchmark", "render_masks_grpc_roundtrip"},
                              {"image", "224x224 RAW_RGB8 in and out, 2 DECAL anchors, RLE masks"},
                              {"baseline", "GetScene round trip on the same channel (loopback floor)"},
                              {"iterations", iterations},
                              {"on_pixels", on_pixels},
                              {"render_masks_median_us", med},
                              {"render_masks_p99_us", percentile(render_us, 0.99)},
                              {"get_scene_median_us", floor_med},
                              {"get_scene_p99_us", percentile(floor_us, 0.99)},
                              {"ratio_vs_floor", med / floor_med},
                              {"target_median_us", 400}}
                   .dump(2)
            << std::endl;
  return 0;
}
