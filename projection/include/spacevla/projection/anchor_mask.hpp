// Per-step anchor masks (docs/DESIGN.md §5), computed from the current camera and object poses.
//
//   DECAL  pixel p is on iff the first surface hit along the camera ray through p lies within
//          radius_m of the anchor point. Wraps curved surfaces, occlusion-aware by construction. Only
//          pixels inside the projected bounding sphere are traced, as one coherent Embree stream.
//   DISK   a screen-space disk at the projected anchor centre with the sphere's projected radius,
//          hidden entirely when the centre is occluded.
//   FIXED  the paper's prototype: a DECAL mask captured once (FixedMaskStore) and never re-projected.
//
// Visible and hidden pixels. An anchor's surface patch is the part of the ray scene's surfaces that
// lies within radius_m of the anchor point (the surfaces DECAL paints). A pixel belongs to the
// anchor's footprint iff its camera ray meets that patch; the point it shows is the patch's nearest
// point along the ray. The pixel is VISIBLE when that point is the first thing the camera sees, and
// HIDDEN when something lies in front of it: other ray-scene geometry (found exactly, by tracing on
// from the sphere's entry point: the patch behind the first hit), or, when the caller passes the
// camera's observed depth (DepthView), anything the camera saw more than tolerance_m closer along the
// optical axis than the patch point (the robot arm, a hand, clutter: whatever the ray scene lacks).
// The patch is taken on any ray-scene object, not only the anchor's parent, because the visible
// decal is defined that way too: the hidden part is exactly what the decal would be with the
// occluders removed. DISK: every disk pixel is hidden when the centre is occluded, and a pixel is
// hidden by depth when the camera saw something closer than the sphere's front (centre depth - r).
#pragma once

#include <embree3/rtcore.h>

#include <cmath>
#include <cstdint>
#include <functional>
#include <map>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "spacevla/projection/camera.hpp"
#include "spacevla/projection/ray_scene.hpp"

namespace spacevla::projection {

enum class MaskMode { kDecal, kDisk, kFixed };

// Labels of AnchorMask::roi_mask.
inline constexpr uint8_t kMaskOff = 0;
inline constexpr uint8_t kMaskHidden = 128;   // in the footprint, behind something the camera sees
inline constexpr uint8_t kMaskVisible = 255;  // in the footprint and seen directly

// Observed depth, depth 0.01 m in front of the anchor surface still counts as seeing the surface:
// simulated depth agrees with the ray scene to float precision, and a gripper pad touching the
// surface should not hide the anchor it is grasping; consumer RGB-D cameras are noisier (about 1 %
// of the range) and may ask for more (RenderMasksRequest.depth_tolerance_m).
inline constexpr double kDefaultDepthTolerance_m = 0.01;

// An observed depth image aligned with the camera's pixels: width x height floats, row-major,
// top-left origin, metres along the optical axis (z of the OpenCV optical frame). 0 and +inf mean
// "nothing known / nothing seen": they hide nothing. The caller validates values (finite or +inf,
// >= 0); the renderer only reads.
struct DepthView {
  const float* depth_m = nullptr;
  int width = 0, height = 0;
  double tolerance_m = kDefaultDepthTolerance_m;

  // True when the camera saw something at pixel (u, v) closer than z_m - tolerance_m.
  bool hides(int u, int v, double z_m) const {
    const float d = depth_m[static_cast<size_t>(v) * width + u];
    return d > 0.0f && d < z_m - tolerance_m;  // +inf and 0 fail the test
  }
};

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
  cv::Mat1b roi_mask;       // roi.size(), kMaskVisible / kMaskHidden / kMaskOff; a view into `storage`
  cv::Rect bbox;            // tight box of the visible ("on") pixels, image coordinates; empty when none
  int pixel_count = 0;      // visible pixels
  cv::Rect hidden_bbox;     // tight box of the hidden pixels; empty when none
  int hidden_pixel_count = 0;  // footprint pixels hidden behind other geometry or observed depth
  Vector2d centre_px = Vector2d::Zero();  // projected anchor origin (valid when centre_in_front)
  bool centre_in_front = false;
  bool occluded = false;    // the anchor origin is hidden (ray scene, or observed depth at its pixel)
  double visible_fraction = 0;   // visible / (visible + hidden) pixels; 0 when both are 0
  std::vector<uint8_t> storage;

  bool on(int u, int v) const;              // visible; image coordinates; false outside roi
  bool hidden(int u, int v) const;          // hidden; image coordinates; false outside roi
  // 255 where the label is `label`, else 0. Allocates: for tests and tools.
  cv::Mat1b full_frame(int width, int height, uint8_t label = kMaskVisible) const;
  AnchorMask clone() const;                 // deep copy with its own storage
};

// Stateful only for reusable buffers and the per-intrinsics ray table; one per thread.
class MaskRenderer {
 public:
  // DECAL or DISK (FIXED is DECAL captured once: see FixedMaskStore). `scene` must be committed.
  // `depth` (optional, of the camera's size) adds the observed occluders. `cancelled`, when set, is
  // polled between rows of ray tiles (and of a distorted camera's ray table); true abandons the mask
  // and render returns false (*out is then unspecified).
  bool render(const RayScene& scene, const Camera& camera, const MaskAnchor& anchor, MaskMode mode,
              AnchorMask* out, const DepthView* depth = nullptr, const std::function<bool()>& cancelled = {});
  // Returns every buffer's memory (after an unusually large request); the next call re-allocates.
  void release();

  // The naive baseline, for benchmarks and cross-checks: a full-frame first-hit depth pass, then the
  // same per-pixel DECAL test for any number of anchors.
  void depth_pass(const RayScene& scene, const Camera& camera);
  void decal_from_depth_pass(const Camera& camera, const MaskAnchor& anchor, AnchorMask* out) const;

 private:
  bool decal(const RayScene& scene, const Camera& camera, const Vector3d& c_cam, const MaskAnchor& anchor,
             const DepthView* depth, AnchorMask* out, const std::function<bool()>& cancelled);
  void row_intervals(const Camera& camera, const Vector3d& c_cam, double radius_m, const cv::Rect& roi);
  void disk(const Camera& camera, const Vector3d& c_cam, const MaskAnchor& anchor, bool centre_hidden,
            const DepthView* depth, AnchorMask* out);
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
