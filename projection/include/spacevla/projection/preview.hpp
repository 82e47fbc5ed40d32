// A simple shaded image of a ray scene (Lambert + ambient, one colour per object) used as the base
// frame until the simulator renders.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "spacevla/projection/camera.hpp"
#include "spacevla/projection/ray_scene.hpp"

namespace spacevla::projection {

// `object_rgb[i]` colours object index i (grey when missing). Output is RGB8 of the camera's size.
void render_preview(const RayScene& scene, const Camera& camera, const std::vector<cv::Vec3b>& object_rgb,
                    cv::Mat3b* rgb);

}  // namespace spacevla::projection
