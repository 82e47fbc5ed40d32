// Per-step anchor masks (DESIGN.md §5), computed from the current camera and object poses.
//
//   DECAL  pixel p is on iff the first surface hit along the camera ray through p lies within
//          radius_m of the anchor point. Wraps curved surfaces, occlusion-aware by construction. Only
//          pixels inside the projected bounding sphere are traced, as one coherent Embree stream.
//   DISK   a screen-space disk at the projected anchor centre with the sphere's projected radius,
//          hidden entirely when the centre is occluded.
//   FIXED  the paper's prototype: a DECAL mask captured once (FixedMaskStore) and never re-projected.
#pragma once

#include <embree3/rtcore.h>

#include <cmath>
#include <functional>
#include <map>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "spacevla/projection/camera.hpp"
#include "spacevla/projection/ray_scene.hpp"

namespace spacevla::projection {

enum class MaskMode { kDecal, kDisk, kFixed };

// A sphere of radius_m around an anchor origin, both in the world frame at this step.
struct MaskAnchor {
  Vector3d p_world = Vector3d::Zero();
  double radius_m = 0.02;
};

// One anchor's mask for one camera. The mask is stored only over `roi` (the traced region, image
// coordinates); everything outside it is off. Buffers are reused across calls: no allocation once
// a mask has seen its largest region.
struct AnchorMask {
  cv::Rect roi;             // traced region, clipped to the image
  cv::Mat1b roi_mask;       // roi.size(), 255 = on, 0 = off; a view into `storage`
  cv::Rect bbox;            // tight box of the on pixels, image coordinates; empty when none
  int pixel_count = 0;      // on pixels
  int occluded_pixel_count = 0;  // DECAL: decal pixels hidden behind other geometry
  Vector2d centre_px = Vector2d::Zero();  // projected anchor origin (valid when centre_in_front)
  bool centre_in_front = false;
  bool occluded = false;    // the anchor origin is hidden by other geometry
  double visible_fraction = 0;   // DECAL: on / (on + occluded pixels); DISK: 0 or 1
  std::vector<uint8_t> storage;

  bool on(int u, int v) const;              // image coordinates; false outside roi
  cv::Mat1b full_frame(int width, int height) const;  // allocates: for tests and tools
  AnchorMask clone() const;                 // deep copy with its own storage
};

// Stateful only for reusable buffers and the per-intrinsics ray table; one per thread.
class MaskRenderer {
 public:
  // DECAL or DISK (FIXED is DECAL captured once: see FixedMaskStore). `scene` must be committed.
  // `cancelled`, when set, is polled between rows of ray tiles (and of a distorted camera's ray
  // table); true abandons the mask and render returns false (*out is then unspecified).
  bool render(const RayScene& scene, const Camera& camera, const MaskAnchor& anchor, MaskMode mode,
              AnchorMask* out, const std::function<bool()>& cancelled = {});
  // Returns every buffer's memory (after an unusually large request); the next call re-allocates.
  void release();

  // The naive baseline, for benchmarks and cross-checks: a full-frame first-hit depth pass, then the
  // same per-pixel DECAL test for any number of anchors.
  void depth_pass(const RayScene& scene, const Camera& camera);
  void decal_from_depth_pass(const Camera& camera, const MaskAnchor& anchor, AnchorMask* out) const;

 private:
  bool decal(const RayScene& scene, const Camera& camera, const Vector3d& c_cam, const MaskAnchor& anchor,
             AnchorMask* out, const std::function<bool()>& cancelled);
  void row_intervals(const Camera& camera, const Vector3d& c_cam, double radius_m, const cv::Rect& roi);
  void disk(const Camera& camera, const Vector3d& c_cam, const MaskAnchor& anchor, AnchorMask* out);
  // Per-call camera set-up for direction(): the ray table for distorted cameras, pinhole constants
  // otherwise.
  bool prepare(const Camera& camera, const std::function<bool()>& cancelled = {});
  // Unit ray direction through pixel (u, v), camera frame. Division-free on the pinhole path: it runs
  // once per traced pixel.
  Eigen::Vector3f direction(int u, int v) const {
    if (directions_ != nullptr) return (*directions_)[static_cast<size_t>(v) * width_ + u];
    const float x = (static_cast<float>(u) - cx_) * inv_fx_, y = (static_cast<float>(v) - cy_) * inv_fy_;
    const float inv_norm = 1.0f / std::sqrt(x * x + y * y + 1.0f);
    return {x * inv_norm, y * inv_norm, inv_norm};
  }

  RayTable table_;
  const std::vector<Eigen::Vector3f>* directions_ = nullptr;  // set per call for distorted cameras
  int width_ = 0;
  float cx_ = 0, cy_ = 0, inv_fx_ = 1, inv_fy_ = 1;
  std::vector<int> row_u_begin_, row_u_end_;  // DECAL: per ROI row, the columns whose rays can meet the sphere
  std::vector<RTCRayHit> rays_;     // DECAL's second (occlusion) pass, in batches; the depth pass
  std::vector<Eigen::Vector3f> depth_points_;  // depth_pass: first-hit world point per pixel
  std::vector<uint8_t> depth_hit_;
};

// The region of the image covered by a sphere (centre in the camera frame): a conservative box of its
// projected silhouette, clipped to the image; the whole image when the sphere crosses the camera
// plane; empty when it lies behind the camera or out of view.
cv::Rect projected_sphere_roi(const Camera& camera, const Vector3d& c_cam, double radius_m);

// Masks captured once and then returned unchanged (the FIXED mode). Keyed by the caller (e.g. scene +
// anchor id + image size).
class FixedMaskStore {
 public:
  const AnchorMask* find(const std::string& key) const;
  void store(const std::string& key, const AnchorMask& mask) { masks_[key] = mask.clone(); }
  void clear() { masks_.clear(); }
  void erase_prefix(const std::string& prefix);

 private:
  std::map<std::string, AnchorMask> masks_;
};

}  // namespace spacevla::projection
