#include "spacevla/projection/preview.hpp"

#include <algorithm>
#include <cmath>

namespace spacevla::projection {

void render_preview(const RayScene& scene, const Camera& camera, const std::vector<cv::Vec3b>& object_rgb,
                    cv::Mat3b* rgb) {
  const int W = camera.intrinsics.width, H = camera.intrinsics.height;
  rgb->create(H, W);
  const Vector3d light = Vector3d(0.4, 0.3, 1.0).normalized();  // world frame, from above
  const Vector3d origin = camera.T_world_cam.translation();
  for (int v = 0; v < H; ++v) {
    cv::Vec3b* row = rgb->ptr<cv::Vec3b>(v);
    for (int u = 0; u < W; ++u) {
      const Vector3d dir = camera.ray_world(Vector2d(u, v));
      const RayHit hit = scene.cast(origin, dir);
      if (!hit.hit) {
        const double t = static_cast<double>(v) / H;  // sky gradient
        row[u] = cv::Vec3b(static_cast<uint8_t>(200 - 60 * t), static_cast<uint8_t>(210 - 60 * t), 230);
        continue;
      }
      const cv::Vec3b base = hit.object_index < static_cast<int>(object_rgb.size())
                                 ? object_rgb[static_cast<size_t>(hit.object_index)]
                                 : cv::Vec3b(170, 170, 170);
      const double shade = 0.35 + 0.65 * std::max(0.0, hit.n_world.dot(light));
      for (int k = 0; k < 3; ++k) row[u][k] = static_cast<uint8_t>(std::min(255.0, base[k] * shade));
    }
  }
}

}  // namespace spacevla::projection
