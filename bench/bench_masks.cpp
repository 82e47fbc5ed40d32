// DECAL masks for 2 anchors at 224x224, 640x480 and 1280x720 against a naive baseline measured in the
// same run: a full-frame Embree depth pass followed by the same per-pixel test; and DECAL with an
// observed depth image (the simulator's or an RGB-D camera's) against DECAL alone. Prints JSON.
#include <iostream>
#include <nlohmann/json.hpp>

#include "bench_scene.hpp"

using namespace spacevla::bench;

int main(int argc, char** argv) {
  const int decal_iterations = argc > 1 ? std::max(10, std::atoi(argv[1])) : 3000;
  const pj::AssetCatalog catalog(SPACEVLA_ASSETS_DIR);
  pj::MeshCache meshes;
  pj::RayScene scene;
  const auto objects = bench_objects();
  for (const BenchObject& o : objects) scene.add_object(o.id, meshes.from_file(catalog.object(o.id).mesh_path, 1.0), o.T_world_object);
  scene.commit();
  const auto anchors = bench_anchors(catalog, objects);

  nlohmann::json results = nlohmann::json::array();
  const int sizes[][2] = {{224, 224}, {640, 480}, {1280, 720}};
  for (const auto& wh : sizes) {
    const pj::Camera camera = bench_camera(wh[0], wh[1]);
    pj::MaskRenderer renderer;
    pj::AnchorMask masks[2];
    int on_pixels = 0;
    auto decal = [&] {
      for (size_t k = 0; k < anchors.size(); ++k) renderer.render(scene, camera, anchors[k], pj::MaskMode::kDecal, &masks[k]);
    };
    decal();  // warm-up: buffers sized once
    on_pixels = masks[0].pixel_count + masks[1].pixel_count;
    const auto decal_us = time_us(decal_iterations, decal);

    // The same with an observed depth image (RenderMasksRequest.depth): every footprint pixel is also
    // tested against it. 5 m everywhere hides nothing, so the masks stay the same.
    const std::vector<float> depth(static_cast<size_t>(wh[0]) * wh[1], 5.0f);
    const pj::DepthView depth_view{depth.data(), wh[0], wh[1]};
    auto decal_depth = [&] {
      for (size_t k = 0; k < anchors.size(); ++k) {
        renderer.render(scene, camera, anchors[k], pj::MaskMode::kDecal, &masks[k], &depth_view);
      }
    };
    decal_depth();
    const auto decal_depth_us = time_us(decal_iterations, decal_depth);
    const bool depth_same = masks[0].pixel_count + masks[1].pixel_count == on_pixels;

    pj::MaskRenderer baseline_renderer;
    pj::AnchorMask baseline_masks[2];
    auto baseline = [&] {
      baseline_renderer.depth_pass(scene, camera);
      for (size_t k = 0; k < anchors.size(); ++k) baseline_renderer.decal_from_depth_pass(camera, anchors[k], &baseline_masks[k]);
    };
    baseline();
    const int baseline_iterations = std::max(5, decal_iterations / (wh[0] * wh[1] / 2000));
    const auto baseline_us = time_us(baseline_iterations, baseline);
    const bool same = baseline_masks[0].pixel_count == masks[0].pixel_count && baseline_masks[1].pixel_count == masks[1].pixel_count;

    // Per-step pose update: move the mug, recommit the top level only.
    int step = 0;
    const auto commit_us = time_us(decal_iterations, [&] {
      pj::Isometry3d T = objects[1].T_world_object;
      T.translation().x() += 1e-4 * (step++ % 2);
      scene.set_pose(1, T);
      scene.commit();
    });

    const double med = percentile(decal_us, 0.5), base_med = percentile(baseline_us, 0.5);
    results.push_back({{"width", wh[0]},
                       {"height", wh[1]},
                       {"anchors", anchors.size()},
                       {"on_pixels", on_pixels},
                       {"traced_region_px", masks[0].roi.area() + masks[1].roi.area()},
                       {"decal_median_us", med},
                       {"decal_p99_us", percentile(decal_us, 0.99)},
                       {"decal_with_depth_median_us", percentile(decal_depth_us, 0.5)},
                       {"depth_cost_ratio", percentile(decal_depth_us, 0.5) / med},
                       {"depth_masks_match", depth_same},
                       {"baseline_median_us", base_med},
                       {"speedup_vs_baseline", base_med / med},
                       {"masks_match_baseline", same},
                       {"pose_update_commit_median_us", percentile(commit_us, 0.5)},
                       {"decal_iterations", decal_iterations},
                       {"baseline_iterations", baseline_iterations}});
  }
  std::cout << nlohmann::json{{"benchmark", "decal_masks"},
                              {"baseline", "full-frame Embree depth pass + per-pixel test"},
                              {"targets", {{"224x224_median_us", 30}, {"224x224_speedup", 20}, {"640x480_median_us", 150}}},
                              {"results", results}}
                   .dump(2)
            << std::endl;
  return 0;
}
