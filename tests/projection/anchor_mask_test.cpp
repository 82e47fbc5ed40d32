// Anchor masks against analytic ground truth: DECAL on a plane (moving, distorted and occluded
// cameras), DECAL vs the naive depth-pass baseline, the projected-sphere ROI, DISK, FixedMaskStore.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "spacevla/projection/anchor_mask.hpp"
#include "spacevla/projection/mesh.hpp"
#include "test_geometry.hpp"

namespace spacevla::projection {
namespace {

using testing::make_box;
using testing::make_icosphere;
using testing::make_plane;
using testing::pinhole;
using testing::share;
using testing::uniform;

constexpr double kBand = 1e-4;  // metres: pixels this close to a boundary are not judged

// Invariants every mask must satisfy: pixel_count and bbox describe exactly the on pixels, on()
// agrees with full_frame(), values are 0 or 255, roi lies in the image.
void expect_consistent(const AnchorMask& m, const Camera& cam, const std::string& what) {
  const int W = cam.intrinsics.width, H = cam.intrinsics.height;
  const cv::Rect image(0, 0, W, H);
  EXPECT_EQ(m.roi & image, m.roi) << what;
  ASSERT_EQ(m.roi_mask.rows, m.roi.height) << what;
  ASSERT_EQ(m.roi_mask.cols, m.roi.width) << what;
  const cv::Mat1b full = m.full_frame(W, H);
  ASSERT_EQ(full.rows, H);
  ASSERT_EQ(full.cols, W);
  EXPECT_EQ(cv::countNonZero(full), m.pixel_count) << what;
  std::vector<cv::Point> on;
  if (m.pixel_count > 0) cv::findNonZero(full, on);
  const cv::Rect tight = on.empty() ? cv::Rect() : cv::boundingRect(on);
  EXPECT_EQ(tight, m.bbox) << what;
  // The hidden pixels likewise.
  const cv::Mat1b hidden = m.full_frame(W, H, kMaskHidden);
  EXPECT_EQ(cv::countNonZero(hidden), m.hidden_pixel_count) << what;
  std::vector<cv::Point> hid;
  if (m.hidden_pixel_count > 0) cv::findNonZero(hidden, hid);
  EXPECT_EQ(hid.empty() ? cv::Rect() : cv::boundingRect(hid), m.hidden_bbox) << what;
  const int total = m.pixel_count + m.hidden_pixel_count;
  EXPECT_DOUBLE_EQ(m.visible_fraction, total ? static_cast<double>(m.pixel_count) / total : 0.0) << what;
  int bad_values = 0, on_disagrees = 0;
  for (int v = -1; v <= H; ++v) {
    for (int u = -1; u <= W; ++u) {
      const bool inside = u >= 0 && v >= 0 && u < W && v < H;
      const uint8_t f = inside ? full(v, u) : 0, h = inside ? hidden(v, u) : 0;
      bad_values += (f != 0 && f != 255) || (f != 0 && h != 0);
      if (m.roi.contains(cv::Point(u, v))) {
        const uint8_t label = m.roi_mask(v - m.roi.y, u - m.roi.x);
        bad_values += label != kMaskOff && label != kMaskHidden && label != kMaskVisible;
      }
      on_disagrees += m.on(u, v) != (f != 0);
      on_disagrees += m.hidden(u, v) != (h != 0);
    }
  }
  EXPECT_EQ(bad_values, 0) << what;
  EXPECT_EQ(on_disagrees, 0) << what;
}

struct Plane {
  Isometry3d T_world_plane;  // plane z = 0 of this frame
  double half;               // square extent
};
struct Box {
  Isometry3d T_world_box;
  Vector3d lo, hi;
};

struct Comparison {
  int mismatches = 0;   // judged pixels where the mask disagrees with the truth
  int ambiguous = 0;    // pixels in a boundary band (not judged)
  int truth_on = 0;     // judged on pixels
  int truth_hidden = 0; // judged pixels where the plane is within r but an occluder is in front
  int hidden_mismatches = 0;  // judged pixels where mask.hidden() disagrees with that
  std::string first_mismatch;
};

// DECAL truth for a scene of one plane and some boxes: pixel on iff the first surface hit along the
// exact (double precision) camera ray lies within r of the anchor.
Comparison compare_decal(const Camera& cam, const Plane& plane, const std::vector<Box>& boxes,
                         const MaskAnchor& anchor, const AnchorMask& mask) {
  Comparison out;
  const Vector3d o = cam.T_world_cam.translation();
  const Vector3d n = plane.T_world_plane.linear().col(2);
  const Isometry3d T_plane_world = plane.T_world_plane.inverse();
  const double inf = std::numeric_limits<double>::infinity();
  for (int v = 0; v < cam.intrinsics.height; ++v) {
    for (int u = 0; u < cam.intrinsics.width; ++u) {
      const Vector3d d = cam.ray_world(Vector2d(u, v));
      double tp = testing::ray_plane(o, d, plane.T_world_plane.translation(), n);
      if (tp < inf) {
        const Vector3d q = T_plane_world * (o + tp * d);
        if (std::abs(q.x()) > plane.half || std::abs(q.y()) > plane.half) tp = inf;
      }
      double tb = inf, tb_in = inf, tb_out = inf;
      for (const Box& b : boxes) {
        const Vector3d e = Vector3d::Constant(kBand);
        tb = std::min(tb, testing::ray_box(o, d, b.T_world_box, b.lo, b.hi));
        tb_in = std::min(tb_in, testing::ray_box(o, d, b.T_world_box, b.lo + e, b.hi - e));
        tb_out = std::min(tb_out, testing::ray_box(o, d, b.T_world_box, b.lo - e, b.hi + e));
      }
      bool ambiguous = (tb_in < inf) != (tb_out < inf);  // grazes a box edge
      const double t = std::min(tp, tb);
      bool truth = false;
      if (t < inf) {
        const double dist = (o + t * d - anchor.p_world).norm();
        ambiguous |= std::abs(dist - anchor.radius_m) <= kBand;
        truth = dist <= anchor.radius_m;
      }
      bool plane_within = false;
      if (tp < inf) {
        const double dp = (o + tp * d - anchor.p_world).norm();
        plane_within = dp <= anchor.radius_m;
        if (tb < tp) ambiguous |= std::abs(dp - anchor.radius_m) <= kBand;
      }
      if (ambiguous) {
        ++out.ambiguous;
        continue;
      }
      out.truth_on += truth;
      const bool truth_hidden = !truth && plane_within && tb < tp;
      out.truth_hidden += truth_hidden;
      out.hidden_mismatches += truth_hidden != mask.hidden(u, v);
      if (truth != mask.on(u, v)) {
        if (out.mismatches == 0) {
          out.first_mismatch = "pixel (" + std::to_string(u) + ", " + std::to_string(v) + ") truth " +
                               std::to_string(truth) + " mask " + std::to_string(mask.on(u, v));
        }
        ++out.mismatches;
      }
    }
  }
  return out;
}

std::shared_ptr<const TriMesh> box_mesh(const Box& b) { return share(make_box(b.lo.cast<float>(), b.hi.cast<float>())); }

// A plane tilted away from the world axes, an anchor on it and tangent axes for orbits.
struct PlaneScene {
  Plane plane;
  MaskAnchor anchor;
  Vector3d e1, e2, n;
  PlaneScene() {
    plane.T_world_plane = make_pose(Vector3d(0.2, -0.1, 0.7),
                                    Quaterniond(Eigen::AngleAxisd(0.4, Vector3d(1, 2, 0.5).normalized())));
    plane.half = 3.0;
    e1 = plane.T_world_plane.linear().col(0);
    e2 = plane.T_world_plane.linear().col(1);
    n = plane.T_world_plane.linear().col(2);
    anchor.p_world = plane.T_world_plane * Vector3d(0.12, -0.07, 0.0);
    anchor.radius_m = 0.05;
  }
  // Camera on an orbit around the anchor; `aim` shifts the look-at target so that the anchor lands
  // off the image centre.
  Isometry3d orbit(double dist, double elevation, double azimuth, const Vector2d& aim) const {
    const Vector3d eye = anchor.p_world + dist * (std::cos(elevation) * (std::cos(azimuth) * e1 + std::sin(azimuth) * e2) +
                                                  std::sin(elevation) * n);
    const Vector3d target = anchor.p_world + aim.x() * e1 + aim.y() * e2;
    return look_at(eye, target, n);
  }
};

TEST(MaskDecal, PlaneMatchesAnalyticTruthOnAnOrbit) {
  const PlaneScene ps;
  RayScene scene;
  scene.add_object("plane", share(make_plane(static_cast<float>(ps.plane.half))), ps.plane.T_world_plane);
  scene.commit();
  MaskRenderer renderer;
  AnchorMask mask;
  std::mt19937_64 rng(1);
  int frames = 0, total_on = 0, total_ambiguous = 0;
  for (int i = 0; i < 24; ++i) {
    const double dist = uniform(rng, 0.35, 1.2);
    const double el = uniform(rng, 0.35, 1.45);
    const double az = 2.0 * M_PI * i / 24.0;
    const Vector2d aim(uniform(rng, -0.25, 0.25) * dist, uniform(rng, -0.2, 0.2) * dist);
    Camera cam = pinhole(160, 120, 140, ps.orbit(dist, el, az, aim));
    if (i % 3 == 1) cam.intrinsics.fy = 150, cam.intrinsics.cx = 77.2, cam.intrinsics.cy = 63.9;
    renderer.render(scene, cam, ps.anchor, MaskMode::kDecal, &mask);
    const std::string what = "orbit frame " + std::to_string(i);
    expect_consistent(mask, cam, what);
    const Vector3d c_cam = cam.T_world_cam.inverse() * ps.anchor.p_world;
    EXPECT_EQ(mask.roi, projected_sphere_roi(cam, c_cam, ps.anchor.radius_m)) << what;
    const Comparison cmp = compare_decal(cam, ps.plane, {}, ps.anchor, mask);
    EXPECT_EQ(cmp.mismatches, 0) << what << ": " << cmp.first_mismatch;
    EXPECT_LE(std::abs(cmp.truth_on - mask.pixel_count), cmp.ambiguous) << what;
    EXPECT_FALSE(mask.occluded) << what;
    EXPECT_TRUE(mask.centre_in_front);
    EXPECT_EQ(mask.hidden_pixel_count, 0) << what;
    if (mask.pixel_count > 0) {
      EXPECT_DOUBLE_EQ(mask.visible_fraction, 1.0);
    }
    Vector2d uv;
    ASSERT_TRUE(cam.project_world(ps.anchor.p_world, &uv));
    EXPECT_LT((mask.centre_px - uv).norm(), 1e-9);
    total_on += cmp.truth_on;
    total_ambiguous += cmp.ambiguous;
    ++frames;
  }
  EXPECT_EQ(frames, 24);
  EXPECT_GT(total_on, 24 * 100);              // the anchor is in view and sizeable in every frame
  EXPECT_LT(total_ambiguous, total_on / 50);  // the unjudged band is thin
}

TEST(MaskDecal, DistortedCameraMatchesAnalyticTruth) {
  const PlaneScene ps;
  RayScene scene;
  scene.add_object("plane", share(make_plane(static_cast<float>(ps.plane.half))), ps.plane.T_world_plane);
  scene.commit();
  MaskRenderer renderer;
  AnchorMask mask;
  std::mt19937_64 rng(2);
  int total_on = 0;
  for (int i = 0; i < 12; ++i) {
    const double dist = uniform(rng, 0.4, 1.0);
    // Aim so that the anchor lands anywhere, including near the (most distorted) corners.
    const Vector2d aim(uniform(rng, -0.4, 0.4) * dist, uniform(rng, -0.3, 0.3) * dist);
    Camera cam = pinhole(160, 120, 140, ps.orbit(dist, uniform(rng, 0.5, 1.4), uniform(rng, 0, 2 * M_PI), aim));
    cam.distortion = Distortion{-0.25 + 0.04 * (i % 4), 0.06, 0.003, -0.004, 0.01};
    if (i % 2) cam.distortion = Distortion{0.15, -0.05, -0.002, 0.002, 0.0};  // pincushion
    renderer.render(scene, cam, ps.anchor, MaskMode::kDecal, &mask);
    const std::string what = "distorted frame " + std::to_string(i);
    expect_consistent(mask, cam, what);
    const Comparison cmp = compare_decal(cam, ps.plane, {}, ps.anchor, mask);
    EXPECT_EQ(cmp.mismatches, 0) << what << ": " << cmp.first_mismatch;
    total_on += cmp.truth_on;
  }
  EXPECT_GT(total_on, 12 * 50);
}

// An occluding slab half-way between the camera and the anchor, in camera-aligned coordinates,
// covering the image to the right of a vertical line at `frac` decal radii from the anchor centre.
Box occluder_for(const Camera& cam, const MaskAnchor& anchor, double frac) {
  const Vector3d c_cam = cam.T_world_cam.inverse() * anchor.p_world;
  const double z_mid = 0.5 * c_cam.z();
  const double x_centre = c_cam.x() * z_mid / c_cam.z();
  const double r_mid = anchor.radius_m * z_mid / c_cam.z();
  Box b;
  b.T_world_box = cam.T_world_cam * make_pose(Vector3d(0, 0, z_mid), Quaterniond::Identity());
  b.lo = Vector3d(x_centre + frac * r_mid, -0.4, -0.005);
  b.hi = Vector3d(x_centre + 1.0, 0.4, 0.005);
  return b;
}

TEST(MaskDecal, OccluderHidesPartOfTheDecal) {
  const PlaneScene ps;
  MaskRenderer renderer;
  AnchorMask mask;
  std::mt19937_64 rng(3);
  for (int i = 0; i < 8; ++i) {
    const double dist = uniform(rng, 0.5, 1.0);
    Camera cam = pinhole(160, 120, 140, ps.orbit(dist, uniform(rng, 0.6, 1.3), 0.8 * i, Vector2d(0.02, -0.01)));
    if (i % 2) cam.distortion = Distortion{-0.2, 0.05, 0.001, 0.002, 0.0};
    for (double frac : {0.35, -0.3}) {  // +: the centre stays visible; -: the centre is hidden
      const Box occ = occluder_for(cam, ps.anchor, frac);
      RayScene scene;
      scene.add_object("plane", share(make_plane(static_cast<float>(ps.plane.half))), ps.plane.T_world_plane);
      scene.add_object("occluder", box_mesh(occ), occ.T_world_box);
      scene.commit();
      renderer.render(scene, cam, ps.anchor, MaskMode::kDecal, &mask);
      const std::string what = "frame " + std::to_string(i) + " frac " + std::to_string(frac);
      expect_consistent(mask, cam, what);
      const Comparison cmp = compare_decal(cam, ps.plane, {occ}, ps.anchor, mask);
      EXPECT_EQ(cmp.mismatches, 0) << what << ": " << cmp.first_mismatch;
      EXPECT_EQ(cmp.hidden_mismatches, 0) << what;
      EXPECT_GT(cmp.truth_hidden, 10) << what;
      EXPECT_GT(mask.hidden_pixel_count, 0) << what;
      EXPECT_LE(std::abs(mask.hidden_pixel_count - cmp.truth_hidden), cmp.ambiguous) << what;
      EXPECT_GT(mask.visible_fraction, 0.0) << what;
      EXPECT_LT(mask.visible_fraction, 1.0) << what;
      EXPECT_NEAR(mask.visible_fraction,
                  static_cast<double>(mask.pixel_count) / (mask.pixel_count + mask.hidden_pixel_count), 1e-12);
      EXPECT_EQ(mask.occluded, frac < 0) << what;
      // No on pixel lies on the occluder: every on pixel's first hit is the plane.
      const Vector3d o = cam.T_world_cam.translation();
      for (int v = mask.bbox.y; v < mask.bbox.y + mask.bbox.height; ++v)
        for (int u = mask.bbox.x; u < mask.bbox.x + mask.bbox.width; ++u)
          if (mask.on(u, v)) {
            const RayHit h = scene.cast(o, cam.ray_world(Vector2d(u, v)));
            ASSERT_TRUE(h.hit);
            EXPECT_EQ(h.object_index, 0) << what << " pixel " << u << "," << v;
          }
    }
  }
}

// The camera's observed depth of a plane + boxes scene: metres along the optical axis of each
// pixel's exact ray, +inf where nothing is hit.
std::vector<float> analytic_depth(const Camera& cam, const Plane& plane, const std::vector<Box>& boxes) {
  const Vector3d o = cam.T_world_cam.translation();
  const Vector3d n = plane.T_world_plane.linear().col(2);
  const Isometry3d T_plane_world = plane.T_world_plane.inverse();
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<float> depth(static_cast<size_t>(cam.intrinsics.width) * cam.intrinsics.height);
  for (int v = 0; v < cam.intrinsics.height; ++v) {
    for (int u = 0; u < cam.intrinsics.width; ++u) {
      const Vector3d d = cam.ray_world(Vector2d(u, v));
      double t = testing::ray_plane(o, d, plane.T_world_plane.translation(), n);
      if (t < inf) {
        const Vector3d q = T_plane_world * (o + t * d);
        if (std::abs(q.x()) > plane.half || std::abs(q.y()) > plane.half) t = inf;
      }
      for (const Box& b : boxes) t = std::min(t, testing::ray_box(o, d, b.T_world_box, b.lo, b.hi));
      const double z = (cam.T_world_cam.linear().transpose() * d).z();  // optical-axis component
      depth[static_cast<size_t>(v) * cam.intrinsics.width + u] = static_cast<float>(t * z);
    }
  }
  return depth;
}

// The occluder of OccluderHidesPartOfTheDecal, seen only through the observed depth (the ray scene
// holds the plane alone, as the server's holds no robot arm): the same visible and hidden pixels.
TEST(MaskDecal, ObservedDepthHidesLikeGeometry) {
  const PlaneScene ps;
  RayScene scene;
  scene.add_object("plane", share(make_plane(static_cast<float>(ps.plane.half))), ps.plane.T_world_plane);
  scene.commit();
  MaskRenderer renderer;
  AnchorMask mask;
  std::mt19937_64 rng(3);
  int hidden_total = 0;
  for (int i = 0; i < 8; ++i) {
    const double dist = uniform(rng, 0.5, 1.0);
    Camera cam = pinhole(160, 120, 140, ps.orbit(dist, uniform(rng, 0.6, 1.3), 0.8 * i, Vector2d(0.02, -0.01)));
    if (i % 2) cam.distortion = Distortion{-0.2, 0.05, 0.001, 0.002, 0.0};
    for (double frac : {0.35, -0.3}) {
      const Box occ = occluder_for(cam, ps.anchor, frac);
      const std::vector<float> depth = analytic_depth(cam, ps.plane, {occ});
      const DepthView view{depth.data(), cam.intrinsics.width, cam.intrinsics.height};
      renderer.render(scene, cam, ps.anchor, MaskMode::kDecal, &mask, &view);
      const std::string what = "depth frame " + std::to_string(i) + " frac " + std::to_string(frac);
      expect_consistent(mask, cam, what);
      const Comparison cmp = compare_decal(cam, ps.plane, {occ}, ps.anchor, mask);
      EXPECT_EQ(cmp.mismatches, 0) << what << ": " << cmp.first_mismatch;
      EXPECT_EQ(cmp.hidden_mismatches, 0) << what;
      EXPECT_GT(mask.hidden_pixel_count, 10) << what;
      EXPECT_EQ(mask.occluded, frac < 0) << what;
      hidden_total += mask.hidden_pixel_count;

      // Depth of the plane itself, or of anything within the tolerance in front of it, or unknown
      // (0), or nothing seen (+inf), hides nothing.
      std::vector<float> plane_only = analytic_depth(cam, ps.plane, {});
      for (size_t k = 0; k < plane_only.size(); ++k) {
        plane_only[k] = k % 3 == 0 ? 0.0f : k % 3 == 1 ? plane_only[k] - 0.008f : std::numeric_limits<float>::infinity();
      }
      const DepthView near{plane_only.data(), cam.intrinsics.width, cam.intrinsics.height};
      AnchorMask clear, reference;
      renderer.render(scene, cam, ps.anchor, MaskMode::kDecal, &reference);
      renderer.render(scene, cam, ps.anchor, MaskMode::kDecal, &clear, &near);
      EXPECT_EQ(clear.hidden_pixel_count, 0) << what;
      EXPECT_EQ(clear.pixel_count, reference.pixel_count) << what;
      EXPECT_FALSE(clear.occluded) << what;
    }
  }
  EXPECT_GT(hidden_total, 16 * 10);
}

TEST(MaskDecal, EdgeCasesBehindOutOfViewAndInside) {
  const PlaneScene ps;
  RayScene scene;
  scene.add_object("plane", share(make_plane(static_cast<float>(ps.plane.half))), ps.plane.T_world_plane);
  scene.commit();
  MaskRenderer renderer;
  AnchorMask mask;
  const Vector3d c = ps.anchor.p_world;

  // Behind the camera: the camera looks away from the anchor.
  {
    const Vector3d eye = c + 0.5 * ps.n;
    Camera cam = pinhole(160, 120, 140, look_at(eye, eye + ps.n, ps.e1));
    for (MaskMode mode : {MaskMode::kDecal, MaskMode::kDisk}) {
      renderer.render(scene, cam, ps.anchor, mode, &mask);
      EXPECT_FALSE(mask.centre_in_front);
      EXPECT_EQ(mask.pixel_count, 0);
      EXPECT_EQ(mask.roi.area(), 0);
      EXPECT_TRUE(mask.bbox.empty());
      EXPECT_FALSE(mask.occluded);
      EXPECT_EQ(mask.visible_fraction, 0.0);
      expect_consistent(mask, cam, "behind");
    }
  }
  // In front but out of view (far to the side).
  {
    const Vector3d eye = c + 0.6 * ps.n;
    Camera cam = pinhole(160, 120, 140, look_at(eye, c + 2.0 * ps.e1, ps.n));
    const Vector3d c_cam = cam.T_world_cam.inverse() * c;
    ASSERT_GT(c_cam.z(), 0.0);
    Vector2d uv;
    ASSERT_TRUE(cam.project_cam(c_cam, &uv));
    ASSERT_TRUE(uv.x() < -50 || uv.x() > 210 || uv.y() < -50 || uv.y() > 170) << uv.transpose();
    for (MaskMode mode : {MaskMode::kDecal, MaskMode::kDisk}) {
      renderer.render(scene, cam, ps.anchor, mode, &mask);
      EXPECT_TRUE(mask.centre_in_front);
      EXPECT_EQ(mask.pixel_count, 0);
      EXPECT_EQ(mask.roi.area(), 0);
      expect_consistent(mask, cam, "out of view");
    }
  }
  // Half out of view: the anchor centre just beyond the left image border.
  {
    Camera cam = pinhole(160, 120, 140, ps.orbit(0.5, 1.2, 0.3, Vector2d::Zero()));
    // Shift the principal point so the anchor projects to u = -3.
    const Vector3d c_cam = cam.T_world_cam.inverse() * c;
    cam.intrinsics.cx = -3.0 - cam.intrinsics.fx * c_cam.x() / c_cam.z();
    renderer.render(scene, cam, ps.anchor, MaskMode::kDecal, &mask);
    expect_consistent(mask, cam, "half out of view");
    EXPECT_EQ(mask.roi.x, 0);
    const Comparison cmp = compare_decal(cam, ps.plane, {}, ps.anchor, mask);
    EXPECT_EQ(cmp.mismatches, 0) << cmp.first_mismatch;
    EXPECT_GT(cmp.truth_on, 50);
  }
  // Camera inside the anchor sphere, looking at the plane obliquely: the ROI is the whole image.
  for (double h : {0.03, 0.049}) {
    const Vector3d eye = c + h * (0.6 * ps.n + 0.8 * ps.e2).normalized();
    Camera cam = pinhole(160, 120, 140, look_at(eye, c - 0.05 * ps.e2, ps.n));
    ASSERT_LT((eye - c).norm(), ps.anchor.radius_m);
    renderer.render(scene, cam, ps.anchor, MaskMode::kDecal, &mask);
    EXPECT_EQ(mask.roi, cv::Rect(0, 0, 160, 120));
    expect_consistent(mask, cam, "inside");
    const Comparison cmp = compare_decal(cam, ps.plane, {}, ps.anchor, mask);
    EXPECT_EQ(cmp.mismatches, 0) << cmp.first_mismatch;
    EXPECT_GT(cmp.truth_on, 1000);
    EXPECT_LT(cmp.truth_on, 160 * 120);  // the decal edge is in view
    renderer.render(scene, cam, ps.anchor, MaskMode::kDisk, &mask);  // must not crash
    expect_consistent(mask, cam, "inside disk");
  }
  // The sphere crosses the camera plane (camera just outside it): whole image traced.
  {
    const Vector3d eye = c + 0.06 * ps.n;
    Camera cam = pinhole(160, 120, 140, look_at(eye, c + 0.06 * ps.e1, ps.n));  // 45 degrees down
    const Vector3d c_cam = cam.T_world_cam.inverse() * c;
    ASSERT_LT(c_cam.z(), ps.anchor.radius_m);
    renderer.render(scene, cam, ps.anchor, MaskMode::kDecal, &mask);
    EXPECT_EQ(mask.roi, cv::Rect(0, 0, 160, 120));
    expect_consistent(mask, cam, "crossing");
    const Comparison cmp = compare_decal(cam, ps.plane, {}, ps.anchor, mask);
    EXPECT_EQ(cmp.mismatches, 0) << cmp.first_mismatch;
    EXPECT_GT(cmp.truth_on, 100);
  }
}

// The renderer's DECAL must equal the naive full-frame baseline pixel for pixel.
void expect_same_as_naive(MaskRenderer* r, const RayScene& scene, const Camera& cam, const MaskAnchor& anchor,
                          const std::string& what, int* on_total) {
  AnchorMask fast, naive;
  r->render(scene, cam, anchor, MaskMode::kDecal, &fast);
  r->depth_pass(scene, cam);
  r->decal_from_depth_pass(cam, anchor, &naive);
  expect_consistent(fast, cam, what + " (decal)");
  expect_consistent(naive, cam, what + " (naive)");
  const cv::Mat1b a = fast.full_frame(cam.intrinsics.width, cam.intrinsics.height);
  const cv::Mat1b b = naive.full_frame(cam.intrinsics.width, cam.intrinsics.height);
  cv::Mat1b diff;
  cv::absdiff(a, b, diff);
  EXPECT_EQ(cv::countNonZero(diff), 0) << what;
  EXPECT_EQ(fast.pixel_count, naive.pixel_count) << what;
  EXPECT_EQ(fast.bbox, naive.bbox) << what;
  *on_total += fast.pixel_count;
}

TEST(MaskDecal, SameAsNaiveBaselineOnSeveralScenes) {
  MaskRenderer renderer;
  std::mt19937_64 rng(4);
  int on_total = 0, cases = 0;

  // 1. The tilted plane with an occluder.
  {
    const PlaneScene ps;
    Camera cam = pinhole(160, 120, 140, ps.orbit(0.7, 0.9, 0.4, Vector2d(0.03, 0.0)));
    const Box occ = occluder_for(cam, ps.anchor, 0.2);
    RayScene scene;
    scene.add_object("plane", share(make_plane(3.0f)), ps.plane.T_world_plane);
    scene.add_object("occ", box_mesh(occ), occ.T_world_box);
    scene.commit();
    expect_same_as_naive(&renderer, scene, cam, ps.anchor, "plane+occluder", &on_total);
    cam.distortion = Distortion{-0.2, 0.05, 0.001, 0.002, 0.0};
    expect_same_as_naive(&renderer, scene, cam, ps.anchor, "plane+occluder distorted", &on_total);
    cases += 2;
  }
  // 2. A sphere: the decal wraps a curved surface; anchors on and off the surface.
  {
    RayScene scene;
    const Vector3d centre(0.0, 0.0, 1.0);
    scene.add_object("ball", share(make_icosphere(0.15f, 3)), make_pose(centre, Quaterniond::Identity()));
    scene.commit();
    for (int i = 0; i < 6; ++i) {
      const Vector3d dir = testing::random_unit(rng);
      MaskAnchor a;
      a.p_world = centre + 0.15 * dir;
      a.radius_m = uniform(rng, 0.02, 0.08);
      const Vector3d eye = centre + (dir + 0.5 * testing::random_unit(rng)).normalized() * uniform(rng, 0.4, 0.9);
      Camera cam = pinhole(128, 96, 110, look_at(eye, centre));
      if (i % 2) cam.distortion = Distortion{0.1, -0.02, 0.0, 0.001, 0.0};
      expect_same_as_naive(&renderer, scene, cam, a, "sphere " + std::to_string(i), &on_total);
      ++cases;
    }
  }
  // 3. The committed mug on the committed table, anchors at the manifest's grasp points.
  {
    MeshCache cache;
    const std::string dir = std::string(SPACEVLA_ASSETS_DIR) + "/meshes/";
    RayScene scene;
    const Isometry3d T_world_table = make_pose(Vector3d(0.4, 0.0, 0.75), Quaterniond::Identity());
    const Isometry3d T_world_mug =
        T_world_table * make_pose(Vector3d(0.05, 0.1, 0.0), Quaterniond(Eigen::AngleAxisd(0.7, Vector3d::UnitZ())));
    scene.add_object("table", cache.from_file(dir + "table.obj", 1.0), T_world_table);
    scene.add_object("mug", cache.from_file(dir + "mug.obj", 1.0), T_world_mug);
    scene.commit();
    const std::vector<std::pair<Vector3d, double>> anchors = {
        {T_world_mug * Vector3d(0.075, 0.0, 0.05), 0.02},    // handle
        {T_world_mug * Vector3d(-0.038, 0.0, 0.095), 0.02},  // rim
        {T_world_mug * Vector3d(0.0, 0.0, 0.05), 0.05},      // inside the body: wraps walls and interior
        {T_world_table * Vector3d(-0.2, -0.15, 0.0), 0.04},  // a place anchor on the table top
    };
    for (int i = 0; i < 6; ++i) {
      const double az = 0.9 * i, el = 0.4 + 0.15 * i;
      const Vector3d target = T_world_mug * Vector3d(0, 0, 0.05);
      const Vector3d eye = target + 0.45 * Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      Camera cam = pinhole(160, 120, 150, look_at(eye, target));
      if (i % 3 == 2) cam.distortion = Distortion{-0.15, 0.03, 0.001, -0.001, 0.0};
      for (size_t k = 0; k < anchors.size(); ++k) {
        MaskAnchor a;
        a.p_world = anchors[k].first;
        a.radius_m = anchors[k].second;
        expect_same_as_naive(&renderer, scene, cam, a, "mug view " + std::to_string(i) + " anchor " + std::to_string(k),
                             &on_total);
        ++cases;
      }
    }
  }
  // 4. Far, zoomed cameras (2-15 m, the decal ~15 px across): the ray/sphere culling must not lose
  //    boundary pixels to float cancellation.
  {
    RayScene scene;
    scene.add_object("floor", share(make_plane(50.0f)), Isometry3d::Identity());
    scene.commit();
    for (int i = 0; i < 16; ++i) {
      const double dist = uniform(rng, 2.0, 15.0);
      MaskAnchor a;
      a.p_world = Vector3d(uniform(rng, -1, 1), uniform(rng, -1, 1), 0.0);
      a.radius_m = uniform(rng, 0.01, 0.03);
      const Vector3d eye =
          a.p_world + dist * Vector3d(uniform(rng, -0.5, 0.5), uniform(rng, -0.5, 0.5), 1.0).normalized();
      Camera cam = pinhole(160, 120, 15.0 * dist / a.radius_m, look_at(eye, a.p_world));
      expect_same_as_naive(&renderer, scene, cam, a, "far camera " + std::to_string(i), &on_total);
      ++cases;
    }
  }
  EXPECT_EQ(cases, 8 + 24 + 16);
  EXPECT_GT(on_total, 5000);
}

TEST(MaskDecal, ProjectedSphereRoiOfFarOffscreenSpheresIsEmpty) {
  Camera cam = pinhole(160, 120, 140);
  for (bool distorted : {false, true}) {
    cam.distortion = distorted ? Distortion{0.1, 0.01, 0.0, 0.0, 0.0} : Distortion{};
    for (const Vector3d& c : {Vector3d(1e4, 0, 1), Vector3d(-1e4, 5, 1), Vector3d(0, 1e5, 1.0),
                              Vector3d(0, -1e5, 1.0), Vector3d(1e7, 1e7, 1), Vector3d(30, 0, 1)}) {
      for (double r : {0.01, 0.5}) {
        EXPECT_EQ(projected_sphere_roi(cam, c, r).area(), 0) << c.transpose() << " r " << r;
      }
    }
  }
  // Behind the camera: empty; around the camera: the whole image.
  EXPECT_EQ(projected_sphere_roi(cam, Vector3d(0, 0, -1), 0.5).area(), 0);
  EXPECT_EQ(projected_sphere_roi(cam, Vector3d(0, 0, 0.1), 0.5), cv::Rect(0, 0, 160, 120));
  EXPECT_EQ(projected_sphere_roi(cam, Vector3d(0.3, 0, 0.0), 0.1), cv::Rect(0, 0, 160, 120));
}

TEST(MaskDecal, ProjectedSphereRoiContainsEveryPixelWhoseRayMeetsTheSphere) {
  std::mt19937_64 rng(5);
  int judged = 0, cameras = 0;
  for (int i = 0; i < 400; ++i) {
    Camera cam = pinhole(64, 48, uniform(rng, 30, 90));
    cam.intrinsics.cx += uniform(rng, -3, 3);
    cam.intrinsics.cy += uniform(rng, -3, 3);
    if (i % 2) cam.distortion = Distortion{uniform(rng, -0.3, 0.3), uniform(rng, -0.05, 0.05), uniform(rng, -0.01, 0.01),
                                           uniform(rng, -0.01, 0.01), 0.0};
    const double r = uniform(rng, 0.01, 0.3);
    const Vector3d c(uniform(rng, -1, 1), uniform(rng, -0.8, 0.8), uniform(rng, -0.2, 2.0));
    if (!testing::distortion_invertible_over_image(cam)) continue;  // no meaningful pixel rays
    ++cameras;
    const cv::Rect roi = projected_sphere_roi(cam, c, r);
    EXPECT_EQ(roi & cv::Rect(0, 0, 64, 48), roi);
    int inside = 0;
    for (int v = 0; v < 48; ++v) {
      for (int u = 0; u < 64; ++u) {
        const Vector3d d = cam.ray_cam(Vector2d(u, v));
        if (testing::ray_sphere(Vector3d::Zero(), d, c, r) == std::numeric_limits<double>::infinity()) continue;
        ++inside;
        EXPECT_TRUE(roi.contains(cv::Point(u, v))) << "case " << i << " pixel " << u << "," << v << " roi " << roi;
      }
    }
    // Not much bigger than the silhouette (undistorted cameras, sphere well in front): the silhouette
    // spans f (tan(theta + alpha) - tan(theta - alpha)) along its longest (radial) direction.
    const double theta = std::atan2(c.head<2>().norm(), c.z()), alpha = std::asin(std::min(1.0, r / c.norm()));
    if (cam.distortion.is_zero() && c.z() - r > 0.1 && theta + alpha < 1.3 && inside > 0) {
      const double extent = cam.intrinsics.fx * (std::tan(theta + alpha) - std::tan(theta - alpha));
      EXPECT_LE(roi.width, 1.01 * extent + 5) << "case " << i;
      EXPECT_LE(roi.height, 1.01 * extent + 5) << "case " << i;
    }
    judged += inside;
  }
  EXPECT_GT(cameras, 300);
  EXPECT_GT(judged, 10000);

  // Large projected spheres (tens to hundreds of pixels across): a box that only just covers the
  // silhouette must still cover it.
  int large = 0;
  for (int i = 0; i < 40; ++i) {
    Camera cam = pinhole(320, 240, uniform(rng, 250, 400));
    if (i % 2) cam.distortion = Distortion{uniform(rng, -0.2, 0.2), uniform(rng, -0.03, 0.03), 0.0, 0.0, 0.0};
    if (!testing::distortion_invertible_over_image(cam)) continue;
    const double r = uniform(rng, 0.05, 0.2);
    const Vector3d c(uniform(rng, -0.3, 0.3), uniform(rng, -0.2, 0.2), uniform(rng, 2.5 * r, 1.5));
    const cv::Rect roi = projected_sphere_roi(cam, c, r);
    for (int v = 0; v < 240; ++v)
      for (int u = 0; u < 320; ++u) {
        if (testing::ray_sphere(Vector3d::Zero(), cam.ray_cam(Vector2d(u, v)), c, r) ==
            std::numeric_limits<double>::infinity())
          continue;
        ++large;
        ASSERT_TRUE(roi.contains(cv::Point(u, v))) << "large case " << i << " pixel " << u << "," << v << " roi " << roi;
      }
  }
  EXPECT_GT(large, 100000);
}

// ---- DISK ----------------------------------------------------------------------------------------

TEST(MaskDisk, RadiusIsFocalTimesRadiusOverDepth) {
  RayScene empty;
  empty.commit();
  MaskRenderer renderer;
  AnchorMask mask;
  const Camera cam = pinhole(320, 240, 200);
  for (double z : {0.6, 1.0, 2.5}) {
    for (double r : {0.02, 0.05}) {
      MaskAnchor a;
      a.p_world = Vector3d(0, 0, z);
      a.radius_m = r;
      renderer.render(empty, cam, a, MaskMode::kDisk, &mask);
      expect_consistent(mask, cam, "disk");
      EXPECT_LT((mask.centre_px - Vector2d(159.5, 119.5)).norm(), 1e-9);
      EXPECT_FALSE(mask.occluded);
      EXPECT_DOUBLE_EQ(mask.visible_fraction, 1.0);
      const double R = 200 * r / z;
      // The disk's area radius, and pixel by pixel outside a 1 px band.
      EXPECT_NEAR(std::sqrt(mask.pixel_count / M_PI), R, 1.0) << "z " << z << " r " << r;
      for (int v = 0; v < 240; ++v)
        for (int u = 0; u < 320; ++u) {
          const double d = (Vector2d(u, v) - mask.centre_px).norm();
          if (d < R - 1.0) {
            ASSERT_TRUE(mask.on(u, v)) << u << "," << v << " R " << R;
          }
          if (d > R + 1.0) {
            ASSERT_FALSE(mask.on(u, v)) << u << "," << v << " R " << R;
          }
        }
    }
  }
  // Off axis (and with distortion): centred at the projected centre.
  for (bool distorted : {false, true}) {
    Camera c2 = cam;
    if (distorted) c2.distortion = Distortion{-0.1, 0.01, 0.001, 0.001, 0.0};
    MaskAnchor a;
    a.p_world = Vector3d(0.25, -0.15, 1.2);
    a.radius_m = 0.04;
    renderer.render(empty, c2, a, MaskMode::kDisk, &mask);
    expect_consistent(mask, c2, "disk off axis");
    Vector2d uv;
    ASSERT_TRUE(c2.project_world(a.p_world, &uv));
    EXPECT_LT((mask.centre_px - uv).norm(), 1e-9);
    const cv::Mat1b full = mask.full_frame(320, 240);
    const cv::Moments m = cv::moments(full, true);
    ASSERT_GT(m.m00, 0);
    EXPECT_LT((Vector2d(m.m10 / m.m00, m.m01 / m.m00) - uv).norm(), 0.5);
    EXPECT_NEAR(std::sqrt(mask.pixel_count / M_PI), 200 * 0.04 / 1.2, 1.0);
  }
}

TEST(MaskDisk, HiddenEntirelyWhenTheCentreIsOccluded) {
  MaskRenderer renderer;
  AnchorMask mask;
  const Camera cam = pinhole(320, 240, 200);
  MaskAnchor a;
  a.p_world = Vector3d(0, 0, 1.0);
  a.radius_m = 0.05;
  // The anchor sits on a wall facing the camera: the wall itself must not hide it.
  const Box wall{make_pose(Vector3d(0, 0, 1.0), Quaterniond::Identity()), Vector3d(-1, -1, 0), Vector3d(1, 1, 0.02)};
  // A small blocker on the centre ray, and one that covers only part of the disk.
  const Box blocker{make_pose(Vector3d(0, 0, 0.5), Quaterniond::Identity()), Vector3d(-0.005, -0.005, -0.005),
                    Vector3d(0.005, 0.005, 0.005)};
  const Box partial{make_pose(Vector3d(0, 0, 0.5), Quaterniond::Identity()), Vector3d(0.01, -0.1, -0.005),
                    Vector3d(0.1, 0.1, 0.005)};
  int full_count = 0;
  {
    RayScene scene;
    scene.add_object("wall", box_mesh(wall), wall.T_world_box);
    scene.commit();
    renderer.render(scene, cam, a, MaskMode::kDisk, &mask);
    EXPECT_FALSE(mask.occluded);
    EXPECT_GT(mask.pixel_count, 250);
    full_count = mask.pixel_count;
  }
  {
    RayScene scene;
    scene.add_object("wall", box_mesh(wall), wall.T_world_box);
    scene.add_object("partial", box_mesh(partial), partial.T_world_box);
    scene.commit();
    renderer.render(scene, cam, a, MaskMode::kDisk, &mask);
    EXPECT_FALSE(mask.occluded);
    EXPECT_EQ(mask.pixel_count, full_count);  // DISK ignores partial occlusion
    EXPECT_DOUBLE_EQ(mask.visible_fraction, 1.0);
    // DECAL in the same scene does see it.
    AnchorMask decal;
    renderer.render(scene, cam, a, MaskMode::kDecal, &decal);
    EXPECT_FALSE(decal.occluded);
    EXPECT_GT(decal.hidden_pixel_count, 0);
    EXPECT_LT(decal.pixel_count, full_count);
  }
  {
    RayScene scene;
    scene.add_object("wall", box_mesh(wall), wall.T_world_box);
    scene.add_object("blocker", box_mesh(blocker), blocker.T_world_box);
    scene.commit();
    renderer.render(scene, cam, a, MaskMode::kDisk, &mask);
    EXPECT_TRUE(mask.centre_in_front);
    EXPECT_TRUE(mask.occluded);
    EXPECT_EQ(mask.pixel_count, 0);
    EXPECT_TRUE(mask.bbox.empty());
    EXPECT_EQ(mask.visible_fraction, 0.0);
    expect_consistent(mask, cam, "hidden disk");
    // DECAL: the tiny blocker hides the centre but most of the decal stays visible.
    renderer.render(scene, cam, a, MaskMode::kDecal, &mask);
    EXPECT_TRUE(mask.occluded);
    EXPECT_GT(mask.pixel_count, 0);
    EXPECT_GT(mask.visible_fraction, 0.5);
    EXPECT_LT(mask.visible_fraction, 1.0);
  }
}

// ---- FIXED ---------------------------------------------------------------------------------------

// DISK with observed depth: a blocker seen only in the depth hides the disk pixels behind it, and
// a blocker over the centre hides the whole disk (hidden, not dropped: the ghost still shows it).
TEST(MaskDisk, ObservedDepthHidesItsPixels) {
  MaskRenderer renderer;
  const Camera cam = pinhole(320, 240, 200);
  MaskAnchor a;
  a.p_world = Vector3d(0, 0, 1.0);
  a.radius_m = 0.05;
  const Box wall{make_pose(Vector3d(0, 0, 1.0), Quaterniond::Identity()), Vector3d(-1, -1, 0), Vector3d(1, 1, 0.02)};
  RayScene scene;
  scene.add_object("wall", box_mesh(wall), wall.T_world_box);
  scene.commit();
  AnchorMask plain;
  renderer.render(scene, cam, a, MaskMode::kDisk, &plain);
  ASSERT_GT(plain.pixel_count, 250);
  // Right half (u > cx + 3) at 0.5 m: in front of the disk.
  std::vector<float> depth(320 * 240, 1.0f);
  for (int v = 0; v < 240; ++v)
    for (int u = 163; u < 320; ++u) depth[static_cast<size_t>(v) * 320 + u] = 0.5f;
  DepthView view{depth.data(), 320, 240};
  AnchorMask mask;
  renderer.render(scene, cam, a, MaskMode::kDisk, &mask, &view);
  expect_consistent(mask, cam, "disk half behind depth");
  EXPECT_FALSE(mask.occluded);
  EXPECT_EQ(mask.pixel_count + mask.hidden_pixel_count, plain.pixel_count);
  EXPECT_GT(mask.hidden_pixel_count, plain.pixel_count / 4);
  EXPECT_GT(mask.pixel_count, plain.pixel_count / 2);
  for (int v = 0; v < 240; ++v) {
    for (int u = 0; u < 320; ++u) {
      if (plain.on(u, v)) {
        EXPECT_EQ(mask.hidden(u, v), u >= 163) << u << "," << v;
      }
    }
  }
  // Everything at 0.5 m: the centre is hidden, so is every pixel.
  std::fill(depth.begin(), depth.end(), 0.5f);
  renderer.render(scene, cam, a, MaskMode::kDisk, &mask, &view);
  EXPECT_TRUE(mask.occluded);
  EXPECT_EQ(mask.pixel_count, 0);
  EXPECT_EQ(mask.hidden_pixel_count, plain.pixel_count);
  EXPECT_EQ(mask.visible_fraction, 0.0);
}

TEST(FixedMaskStore, StoresAnIndependentDeepCopy) {
  const PlaneScene ps;
  RayScene scene;
  scene.add_object("plane", share(make_plane(3.0f)), ps.plane.T_world_plane);
  scene.commit();
  MaskRenderer renderer;
  AnchorMask live;
  const Camera cam0 = pinhole(160, 120, 140, ps.orbit(0.6, 1.0, 0.0, Vector2d::Zero()));
  renderer.render(scene, cam0, ps.anchor, MaskMode::kDecal, &live);
  ASSERT_GT(live.pixel_count, 100);
  const cv::Mat1b snapshot = live.full_frame(160, 120);
  const AnchorMask fields = live.clone();

  FixedMaskStore store;
  EXPECT_EQ(store.find("scene1/grasp/160x120"), nullptr);
  store.store("scene1/grasp/160x120", live);
  store.store("scene1/place/160x120", live);
  store.store("scene10/grasp/160x120", live);
  store.store("scene2/grasp/160x120", live);
  const AnchorMask* fixed = store.find("scene1/grasp/160x120");
  ASSERT_NE(fixed, nullptr);
  auto expect_equal_to_snapshot = [&](const AnchorMask& m, const std::string& what) {
    cv::Mat1b diff;
    cv::absdiff(m.full_frame(160, 120), snapshot, diff);
    EXPECT_EQ(cv::countNonZero(diff), 0) << what;
    EXPECT_EQ(m.roi, fields.roi) << what;
    EXPECT_EQ(m.bbox, fields.bbox) << what;
    EXPECT_EQ(m.pixel_count, fields.pixel_count) << what;
    EXPECT_EQ(m.hidden_pixel_count, fields.hidden_pixel_count) << what;
    EXPECT_EQ(m.centre_px, fields.centre_px) << what;
    EXPECT_EQ(m.occluded, fields.occluded) << what;
    EXPECT_EQ(m.visible_fraction, fields.visible_fraction) << what;
  };
  expect_equal_to_snapshot(*fixed, "stored");
  EXPECT_NE(fixed->roi_mask.data, live.roi_mask.data);  // its own pixels
  expect_equal_to_snapshot(fields, "clone");

  // Re-render the live mask from other cameras (also a bigger ROI, which reallocates its storage).
  for (double dist : {0.9, 0.3, 0.2}) {
    const Camera cam = pinhole(160, 120, 140, ps.orbit(dist, 0.8, 1.5, Vector2d(0.02, 0.0)));
    renderer.render(scene, cam, ps.anchor, MaskMode::kDecal, &live);
    cv::Mat1b diff;
    cv::absdiff(live.full_frame(160, 120), snapshot, diff);
    EXPECT_GT(cv::countNonZero(diff), 0);  // the live mask did change...
    expect_equal_to_snapshot(*store.find("scene1/grasp/160x120"), "after re-render");  // ...the fixed one did not
  }
  // Storing again replaces.
  store.store("scene2/grasp/160x120", live);
  EXPECT_EQ(store.find("scene2/grasp/160x120")->pixel_count, live.pixel_count);

  store.erase_prefix("scene1/");
  EXPECT_EQ(store.find("scene1/grasp/160x120"), nullptr);
  EXPECT_EQ(store.find("scene1/place/160x120"), nullptr);
  ASSERT_NE(store.find("scene10/grasp/160x120"), nullptr);  // a different scene sharing the characters
  expect_equal_to_snapshot(*store.find("scene10/grasp/160x120"), "scene10");
  EXPECT_NE(store.find("scene2/grasp/160x120"), nullptr);
  store.erase_prefix("nothing-matches");
  EXPECT_NE(store.find("scene2/grasp/160x120"), nullptr);
  store.clear();
  EXPECT_EQ(store.find("scene2/grasp/160x120"), nullptr);
  EXPECT_EQ(store.find("scene10/grasp/160x120"), nullptr);
}

}  // namespace
}  // namespace spacevla::projection
