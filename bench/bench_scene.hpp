// The benchmark tabletop: table, mug and pot from assets/, a camera looking at the mug, and the two
// anchors (grasp on the mug handle, place on the table) in world coordinates.
#pragma once

#include <algorithm>
#include <chrono>
#include <string>
#include <vector>

#include "spacevla/projection/anchor_mask.hpp"
#include "spacevla/projection/asset_catalog.hpp"
#include "spacevla/projection/camera.hpp"
#include "spacevla/projection/ray_scene.hpp"

namespace spacevla::bench {

namespace pj = spacevla::projection;

struct BenchObject {
  std::string id;
  pj::Isometry3d T_world_object;
};

inline std::vector<BenchObject> bench_objects() {
  auto yaw = [](double x, double y, double deg) {
    return pj::make_pose(pj::Vector3d(x, y, 0), pj::Quaterniond(Eigen::AngleAxisd(deg * M_PI / 180, pj::Vector3d::UnitZ())));
  };
  return {{"table", yaw(0.40, 0.0, 0)}, {"mug", yaw(0.42, 0.08, -60)}, {"pot", yaw(0.24, -0.13, 20)}};
}

// A camera 0.55 m from the mug, slightly above, framing mug and table: a typical control-step view.
inline pj::Camera bench_camera(int width, int height) {
  pj::Camera camera;
  const double f = 0.9 * width;
  camera.intrinsics = pj::Intrinsics{width, height, f, f, 0.5 * width - 0.5, 0.5 * height - 0.5};
  camera.T_world_cam = pj::look_at(pj::Vector3d(0.42 + 0.35, 0.08 - 0.35, 0.30), pj::Vector3d(0.42, 0.04, 0.04));
  return camera;
}

// Grasp on the mug handle (r = 2 cm), place on the table (r = 3 cm).
inline std::vector<pj::MaskAnchor> bench_anchors(const pj::AssetCatalog& catalog, const std::vector<BenchObject>& objects) {
  const pj::GraspAffordance& handle = catalog.object("mug").grasp("handle");
  return {{objects[1].T_world_object * handle.p_object, 0.02}, {pj::Vector3d(0.52, -0.10, 0.0), 0.03}};
}

template <typename Fn>
std::vector<double> time_us(int iterations, Fn&& fn) {
  std::vector<double> samples;
  samples.reserve(static_cast<size_t>(iterations));
  for (int i = 0; i < iterations; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    fn();
    samples.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(samples.begin(), samples.end());
  return samples;
}

inline double percentile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return 0;
  const size_t i = std::min(sorted.size() - 1, static_cast<size_t>(q * (sorted.size() - 1) + 0.5));
  return sorted[i];
}

}  // namespace spacevla::bench
