#include "spacevla/projection/anchor_mask.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace spacevla::projection {
namespace {

// Silhouette samples for the projected-sphere box. The sampled polygon is inscribed in the true
// outline, so the sample circle is enlarged by 1/cos(pi/N) to circumscribe it.
constexpr int kSilhouetteSamples = 32;
constexpr int kTile = 4;  // ray emission tile, pixels
// DECAL's second pass traces in batches of this many rays, so its buffer stays small
// however large the traced region is.
constexpr size_t kSecondPassBatch = 4096;

void reset_mask(const cv::Rect& roi, AnchorMask* out) {
  out->roi = roi;
  const size_t needed = static_cast<size_t>(roi.area());
  if (out->storage.size() < needed) out->storage.resize(needed);
  out->roi_mask = cv::Mat1b(roi.height, roi.width, out->storage.data());
  std::fill_n(out->storage.begin(), needed, uint8_t{0});
  out->bbox = cv::Rect();
  out->pixel_count = 0;
  out->hidden_bbox = cv::Rect();
  out->hidden_pixel_count = 0;
  out->occluded = false;
  out->visible_fraction = 0;
}

void init_ray(RTCRayHit* rh, const Eigen::Vector3f& org, const Eigen::Vector3f& dir, float t_near, float t_far) {
  rh->ray.org_x = org.x();
  rh->ray.org_y = org.y();
  rh->ray.org_z = org.z();
  rh->ray.dir_x = dir.x();
  rh->ray.dir_y = dir.y();
  rh->ray.dir_z = dir.z();
  rh->ray.tnear = t_near;
  rh->ray.tfar = t_far;
  rh->ray.time = 0;
  rh->ray.mask = 0xFFFFFFFFu;
  rh->ray.id = 0;
  rh->ray.flags = 0;
  rh->hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh->hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
}

// Grows the tight box and count for an on pixel at image coordinates (u, v).
struct BoxAccumulator {
  int u0 = std::numeric_limits<int>::max(), v0 = std::numeric_limits<int>::max(), u1 = -1, v1 = -1, count = 0;
  void add(int u, int v) {
    u0 = std::min(u0, u);
    v0 = std::min(v0, v);
    u1 = std::max(u1, u);
    v1 = std::max(v1, v);
    ++count;
  }
  cv::Rect box() const { return count ? cv::Rect(u0, v0, u1 - u0 + 1, v1 - v0 + 1) : cv::Rect(); }
  void write(AnchorMask* out) const {
    out->pixel_count = count;
    out->bbox = box();
  }
  void write_hidden(AnchorMask* out) const {
    out->hidden_pixel_count = count;
    out->hidden_bbox = box();
  }
};

// True when the anchor origin is hidden: something lies on the segment camera -> origin, short of the
// origin by more than half the radius (the anchor sits on a surface, which must not hide itself).
// With observed depth: the centre's nearest pixel shows something closer than the centre's depth
// minus half the radius and the tolerance.
bool centre_occluded(const RayScene& scene, const Camera& camera, const MaskAnchor& anchor, const Vector3d& c_cam,
                     const Vector2d& centre_px, const DepthView* depth) {
  const Vector3d o = camera.T_world_cam.translation();
  const Vector3d to = anchor.p_world - o;
  const double dist = to.norm();
  const double t_far = dist - 0.5 * anchor.radius_m;
  if (t_far <= 0) return false;
  if (depth != nullptr) {
    const int u = static_cast<int>(std::lround(centre_px.x())), v = static_cast<int>(std::lround(centre_px.y()));
    if (u >= 0 && v >= 0 && u < depth->width && v < depth->height &&
        depth->hides(u, v, c_cam.z() * (t_far / dist))) {
      return true;
    }
  }
  return scene.cast(o, to / dist, 0.0, t_far).hit;
}

}  // namespace

bool AnchorMask::on(int u, int v) const {
  if (!roi.contains(cv::Point(u, v))) return false;
  return roi_mask(v - roi.y, u - roi.x) == kMaskVisible;
}

bool AnchorMask::hidden(int u, int v) const {
  if (!roi.contains(cv::Point(u, v))) return false;
  return roi_mask(v - roi.y, u - roi.x) == kMaskHidden;
}

cv::Mat1b AnchorMask::full_frame(int width, int height, uint8_t label) const {
  cv::Mat1b full(height, width, uint8_t{0});
  if (roi.area() > 0) {
    cv::Mat1b part;
    cv::compare(roi_mask, label, part, cv::CMP_EQ);
    part.copyTo(full(roi));
  }
  return full;
}

AnchorMask AnchorMask::clone() const {
  AnchorMask copy = *this;
  copy.storage.assign(storage.begin(), storage.begin() + roi.area());
  copy.roi_mask = cv::Mat1b(roi.height, roi.width, copy.storage.data());
  return copy;
}

cv::Rect projected_sphere_roi(const Camera& camera, const Vector3d& c_cam, double radius_m) {
  const int W = camera.intrinsics.width, H = camera.intrinsics.height;
  const cv::Rect image(0, 0, W, H);
  if (c_cam.z() + radius_m <= 0) return {};                    // entirely behind the camera
  const double d = c_cam.norm();
  // Crosses (or nearly touches) the camera plane: its projection is unbounded; trace everything.
  if (c_cam.z() - radius_m <= 1e-3 * radius_m || d <= radius_m * 1.0001) return image;
  const Vector3d axis = c_cam / d;
  const double shrink = 1.0 - (radius_m * radius_m) / (d * d);
  const Vector3d circle_centre = c_cam * shrink;
  const double circle_radius = radius_m * std::sqrt(shrink) / std::cos(M_PI / kSilhouetteSamples);
  const Vector3d e1 = axis.unitOrthogonal();
  const Vector3d e2 = axis.cross(e1);
  double u0 = std::numeric_limits<double>::infinity(), v0 = u0, u1 = -u0, v1 = -u0;
  for (int i = 0; i < kSilhouetteSamples; ++i) {
    const double theta = 2.0 * M_PI * i / kSilhouetteSamples;
    const Vector3d p = circle_centre + circle_radius * (std::cos(theta) * e1 + std::sin(theta) * e2);
    Vector2d uv;
    if (!camera.project_cam(p, &uv)) return image;
    u0 = std::min(u0, uv.x());
    v0 = std::min(v0, uv.y());
    u1 = std::max(u1, uv.x());
    v1 = std::max(v1, uv.y());
  }
  // One pixel of margin for distortion between samples; pixel centres are integers. Clamped on both
  // sides before the cast: a sphere far out of view can project beyond int's range.
  const int iu0 = static_cast<int>(std::floor(std::clamp(u0 - 1.0, -1.0, W + 1.0)));
  const int iv0 = static_cast<int>(std::floor(std::clamp(v0 - 1.0, -1.0, H + 1.0)));
  const int iu1 = static_cast<int>(std::ceil(std::clamp(u1 + 1.0, -1.0, W + 1.0)));
  const int iv1 = static_cast<int>(std::ceil(std::clamp(v1 + 1.0, -1.0, H + 1.0)));
  return cv::Rect(cv::Point(iu0, iv0), cv::Point(iu1 + 1, iv1 + 1)) & image;
}

bool MaskRenderer::prepare(const Camera& camera, const std::function<bool()>& cancelled) {
  directions_ = nullptr;
  if (!camera.distortion.is_zero()) {
    directions_ = table_.directions_for(camera, cancelled);
    if (directions_ == nullptr) return false;
  }
  const Intrinsics& K = camera.intrinsics;
  width_ = K.width;
  cx_ = static_cast<float>(K.cx);
  cy_ = static_cast<float>(K.cy);
  inv_fx_ = static_cast<float>(1.0 / K.fx);
  inv_fy_ = static_cast<float>(1.0 / K.fy);
  return true;
}

void MaskRenderer::release() {
  table_.release();
  directions_ = nullptr;
  std::vector<int>().swap(row_u_begin_);
  std::vector<int>().swap(row_u_end_);
  std::vector<RTCRayHit>().swap(rays_);
  std::vector<Eigen::Vector3f>().swap(depth_points_);
  std::vector<uint8_t>().swap(depth_hit_);
}

bool MaskRenderer::render(const RayScene& scene, const Camera& camera, const MaskAnchor& anchor, MaskMode mode,
                          AnchorMask* out, const DepthView* depth, const std::function<bool()>& cancelled) {
  if (!prepare(camera, cancelled)) return false;
  const Vector3d c_cam = camera.T_world_cam.inverse() * anchor.p_world;
  out->centre_in_front = c_cam.z() > 0;
  if (out->centre_in_front) camera.project_cam(c_cam, &out->centre_px);
  const bool hidden = out->centre_in_front && centre_occluded(scene, camera, anchor, c_cam, out->centre_px, depth);
  if (mode == MaskMode::kDisk) {
    disk(camera, c_cam, anchor, hidden, depth, out);
  } else if (!decal(scene, camera, c_cam, anchor, depth, out, cancelled)) {
    return false;
  }
  out->occluded = hidden;
  const int total = out->pixel_count + out->hidden_pixel_count;
  out->visible_fraction = total > 0 ? static_cast<double>(out->pixel_count) / total : 0.0;
  return true;
}

void MaskRenderer::row_intervals(const Camera& camera, const Vector3d& c_cam, double radius_m, const cv::Rect& roi) {
  row_u_begin_.assign(static_cast<size_t>(roi.height), roi.x);
  row_u_end_.assign(static_cast<size_t>(roi.height), roi.x + roi.width);
  if (directions_ != nullptr) return;  // distorted: rows are curves; test every pixel of the box
  // Pinhole: the ray through (x, y, 1) meets the sphere iff (c.D)^2 >= (|c|^2 - r^2) |D|^2, a
  // quadratic in x for each row. Its root interval, widened by a pixel, bounds the columns to test;
  // the per-pixel test still decides.
  const Intrinsics& K = camera.intrinsics;
  const double k = c_cam.squaredNorm() - radius_m * radius_m;
  if (k <= 0) return;  // camera inside the sphere
  for (int row = 0; row < roi.height; ++row) {
    const double y = (roi.y + row - K.cy) / K.fy;
    const double alpha = c_cam.x(), beta = c_cam.y() * y + c_cam.z(), gamma = y * y + 1.0;
    const double A = alpha * alpha - k, B = 2.0 * alpha * beta, C = beta * beta - k * gamma;
    if (A >= 0) continue;  // not a bounded interval: keep the whole row
    const double disc = B * B - 4.0 * A * C;
    if (disc < 0) {
      row_u_end_[static_cast<size_t>(row)] = roi.x;  // no column of this row meets the sphere
      continue;
    }
    const double s = std::sqrt(disc);
    const double x0 = (-B + s) / (2.0 * A), x1 = (-B - s) / (2.0 * A);  // A < 0: x0 <= x1
    const double u0 = K.cx + K.fx * std::min(x0, x1) - 1.0, u1 = K.cx + K.fx * std::max(x0, x1) + 1.0;
    row_u_begin_[static_cast<size_t>(row)] = std::max(roi.x, static_cast<int>(std::floor(std::max(u0, -1.0))));
    row_u_end_[static_cast<size_t>(row)] =
        std::min(roi.x + roi.width, static_cast<int>(std::ceil(std::min(u1, K.width + 1.0))) + 1);
  }
}

bool MaskRenderer::decal(const RayScene& scene, const Camera& camera, const Vector3d& c_cam,
                         const MaskAnchor& anchor, const DepthView* depth, AnchorMask* out,
                         const std::function<bool()>& cancelled) {
  const cv::Rect roi = projected_sphere_roi(camera, c_cam, anchor.radius_m);
  reset_mask(roi, out);
  if (roi.area() == 0) return true;

  const Eigen::Matrix3f R_world_cam = camera.T_world_cam.linear().cast<float>();
  const Eigen::Vector3f o_world = camera.T_world_cam.translation().cast<float>();
  const Eigen::Vector3f c = c_cam.cast<float>();
  const Eigen::Vector3f c_world = anchor.p_world.cast<float>();
  const float r2 = static_cast<float>(anchor.radius_m * anchor.radius_m);
  // Rays are culled against a slightly inflated sphere, with the discriminant taken from the ray's
  // perpendicular distance (b^2 - (|c|^2 - r^2) cancels catastrophically once |c| >> r). The on/off
  // decision below is the exact per-hit test, so culling must never drop a ray whose hit passes it:
  // otherwise DECAL loses boundary pixels that the full-frame baseline keeps.
  const float r_cull = static_cast<float>(anchor.radius_m * (1.0 + 1e-3));
  const float r_cull2 = r_cull * r_cull;

  const size_t max_rays = std::min(static_cast<size_t>(roi.area()), kSecondPassBatch);
  if (rays_.size() < max_rays) rays_.resize(max_rays);
  row_intervals(camera, c_cam, static_cast<double>(r_cull), roi);

  // Only pixels whose ray meets the anchor sphere can be on; the rest are never traced. Each 4x4
  // pixel tile is one 16-wide Embree packet (lane l = pixel (l % 4, l / 4) of the tile), so that
  // neighbours in both directions traverse the BVH together. The lanes are set up branch-free in the
  // packet's own structure-of-arrays layout, which the compiler vectorises.
  static_assert(kTile * kTile == 16, "one tile per RTCRayHit16 packet");
  alignas(64) RTCRayHit16 packet;
  alignas(64) int valid[16];
  alignas(64) float dx[16], dy[16], dz[16], t_enter[16], t_exit[16];
  for (int l = 0; l < 16; ++l) {  // constant over the call
    packet.ray.org_x[l] = o_world.x();
    packet.ray.org_y[l] = o_world.y();
    packet.ray.org_z[l] = o_world.z();
    packet.ray.tnear[l] = 0.0f;
    packet.ray.time[l] = 0.0f;
    packet.ray.mask[l] = 0xFFFFFFFFu;
    packet.ray.id[l] = static_cast<unsigned>(l);
    packet.ray.flags[l] = 0;
  }
  BoxAccumulator box, hidden_box;
  size_t n_second = 0;  // rays whose first hit is in front of the sphere: is a decal hidden behind?
  auto trace_second_pass = [&] {
    scene.cast_stream(rays_.data(), n_second);
    for (size_t i = 0; i < n_second; ++i) {
      const RTCRayHit& rh = rays_[i];
      if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;
      const Eigen::Vector3f p = o_world + rh.ray.tfar * Eigen::Vector3f(rh.ray.dir_x, rh.ray.dir_y, rh.ray.dir_z);
      if ((p - c_world).squaredNorm() > r2) continue;
      out->storage[rh.ray.id] = kMaskHidden;
      hidden_box.add(roi.x + static_cast<int>(rh.ray.id % static_cast<unsigned>(roi.width)),
                     roi.y + static_cast<int>(rh.ray.id / static_cast<unsigned>(roi.width)));
    }
    n_second = 0;
  };
  const int u_end = roi.x + roi.width, v_end = roi.y + roi.height;
  for (int ty = roi.y; ty < v_end; ty += kTile) {
    if (cancelled && cancelled()) return false;
    // Columns [begin, end) worth testing in each of the tile's rows (empty past the ROI).
    int row_begin[kTile], row_end[kTile];
    int band_begin = u_end, band_end = roi.x;  // the union of the rows' intervals
    for (int r = 0; r < kTile; ++r) {
      const bool inside = ty + r < v_end;
      row_begin[r] = inside ? row_u_begin_[static_cast<size_t>(ty + r - roi.y)] : 0;
      row_end[r] = inside ? row_u_end_[static_cast<size_t>(ty + r - roi.y)] : 0;
      if (row_begin[r] < row_end[r]) {
        band_begin = std::min(band_begin, row_begin[r]);
        band_end = std::max(band_end, row_end[r]);
      }
    }
    // Only the tiles that overlap the band are set up at all: the ROI's corners lie outside the
    // sphere's silhouette, and computing their lanes was a fifth of the call.
    for (int tx = band_begin; tx < band_end; tx += kTile) {
      if (directions_ != nullptr) {
        for (int l = 0; l < 16; ++l) {
          const int u = std::min(tx + (l & 3), u_end - 1), v = std::min(ty + (l >> 2), v_end - 1);
          const Eigen::Vector3f& d = (*directions_)[static_cast<size_t>(v) * width_ + u];
          dx[l] = d.x();
          dy[l] = d.y();
          dz[l] = d.z();
        }
      } else {
        for (int l = 0; l < 16; ++l) {  // the same arithmetic as direction(u, v)
          const float x = (static_cast<float>(tx + (l & 3)) - cx_) * inv_fx_;
          const float y = (static_cast<float>(ty + (l >> 2)) - cy_) * inv_fy_;
          const float inv_norm = 1.0f / std::sqrt(x * x + y * y + 1.0f);
          dx[l] = x * inv_norm;
          dy[l] = y * inv_norm;
          dz[l] = inv_norm;
        }
      }
      alignas(64) float disc[16];
      for (int l = 0; l < 16; ++l) {  // pure float arithmetic: vectorised
        const float b = dx[l] * c.x() + dy[l] * c.y() + dz[l] * c.z();
        const float qx = c.x() - b * dx[l], qy = c.y() - b * dy[l], qz = c.z() - b * dz[l];
        disc[l] = r_cull2 - (qx * qx + qy * qy + qz * qz);
        const float s = std::sqrt(std::fabs(disc[l]));  // lanes with disc < 0 are dropped below
        t_enter[l] = b - s;
        t_exit[l] = b + s;
        packet.ray.dir_x[l] = R_world_cam(0, 0) * dx[l] + R_world_cam(0, 1) * dy[l] + R_world_cam(0, 2) * dz[l];
        packet.ray.dir_y[l] = R_world_cam(1, 0) * dx[l] + R_world_cam(1, 1) * dy[l] + R_world_cam(1, 2) * dz[l];
        packet.ray.dir_z[l] = R_world_cam(2, 0) * dx[l] + R_world_cam(2, 1) * dy[l] + R_world_cam(2, 2) * dz[l];
        packet.ray.tfar[l] = t_exit[l] * (1.0f + 1e-5f);
      }
      int lanes = 0;
      for (int l = 0; l < 16; ++l) {
        const int u = tx + (l & 3);
        const bool ok = (disc[l] >= 0.0f) & (t_exit[l] > 0.0f) & (u >= row_begin[l >> 2]) & (u < row_end[l >> 2]);
        valid[l] = ok ? -1 : 0;
        lanes += ok;
        packet.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID;
        packet.hit.instID[0][l] = RTC_INVALID_GEOMETRY_ID;
      }
      if (lanes == 0) continue;
      scene.cast_packet16(valid, &packet);
      for (int l = 0; l < 16; ++l) {
        if (!valid[l] || packet.hit.geomID[l] == RTC_INVALID_GEOMETRY_ID) continue;
        const Eigen::Vector3f dir(packet.ray.dir_x[l], packet.ray.dir_y[l], packet.ray.dir_z[l]);
        const float t = packet.ray.tfar[l];
        const Eigen::Vector3f p = o_world + t * dir;
        const int u = tx + (l & 3), v = ty + (l >> 2);
        if ((p - c_world).squaredNorm() <= r2) {
          // On the patch. dz is the camera-frame direction's z: t * dz is the optical-axis depth.
          const bool seen = depth == nullptr || !depth->hides(u, v, static_cast<double>(t * dz[l]));
          out->storage[static_cast<size_t>((v - roi.y) * roi.width + (u - roi.x))] = seen ? kMaskVisible : kMaskHidden;
          (seen ? box : hidden_box).add(u, v);
        } else if (t < t_enter[l]) {
          // Something in front of the sphere: re-trace the ray's stretch inside the sphere to find the
          // patch behind it, if any (rare; batched as streams). The pixel goes in the ray's id.
          RTCRayHit& second = rays_[n_second++];
          init_ray(&second, o_world, dir, std::max(0.0f, t_enter[l]), t_exit[l] * (1.0f + 1e-5f));
          second.ray.id = static_cast<unsigned>((v - roi.y) * roi.width + (u - roi.x));
          if (n_second == rays_.size()) trace_second_pass();
        }
      }
    }
  }
  box.write(out);
  if (n_second > 0) trace_second_pass();
  hidden_box.write_hidden(out);
  return true;
}

void MaskRenderer::disk(const Camera& camera, const Vector3d& c_cam, const MaskAnchor& anchor, bool centre_hidden,
                        const DepthView* depth, AnchorMask* out) {
  const cv::Rect roi = out->centre_in_front ? projected_sphere_roi(camera, c_cam, anchor.radius_m) : cv::Rect();
  reset_mask(roi, out);
  if (roi.area() == 0) return;
  // Projected radius: mean distance of the (unenlarged) silhouette from the projected centre.
  const double d = c_cam.norm();
  double radius_px;
  if (d <= anchor.radius_m * 1.0001 || c_cam.z() - anchor.radius_m <= 0) {
    radius_px = std::max(camera.intrinsics.width, camera.intrinsics.height);  // camera inside the sphere
  } else {
    const Vector3d axis = c_cam / d;
    const double shrink = 1.0 - (anchor.radius_m * anchor.radius_m) / (d * d);
    const Vector3d e1 = axis.unitOrthogonal(), e2 = axis.cross(e1);
    double sum = 0;
    for (int i = 0; i < kSilhouetteSamples; ++i) {
      const double theta = 2.0 * M_PI * i / kSilhouetteSamples;
      Vector2d uv;
      camera.project_cam(c_cam * shrink + anchor.radius_m * std::sqrt(shrink) *
                                              (std::cos(theta) * e1 + std::sin(theta) * e2), &uv);
      sum += (uv - out->centre_px).norm();
    }
    radius_px = sum / kSilhouetteSamples;
  }
  const double r2 = radius_px * radius_px;
  const double z_front_m = c_cam.z() - anchor.radius_m;  // the sphere's front along the optical axis
  BoxAccumulator box, hidden_box;
  for (int v = roi.y; v < roi.y + roi.height; ++v) {
    for (int u = roi.x; u < roi.x + roi.width; ++u) {
      const double du = u - out->centre_px.x(), dv = v - out->centre_px.y();
      if (du * du + dv * dv > r2) continue;
      const bool seen = !centre_hidden && (depth == nullptr || !depth->hides(u, v, z_front_m));
      out->roi_mask(v - roi.y, u - roi.x) = seen ? kMaskVisible : kMaskHidden;
      (seen ? box : hidden_box).add(u, v);
    }
  }
  box.write(out);
  hidden_box.write_hidden(out);
}

void MaskRenderer::depth_pass(const RayScene& scene, const Camera& camera) {
  prepare(camera);
  const int W = camera.intrinsics.width, H = camera.intrinsics.height;
  const size_t n = static_cast<size_t>(W) * H;
  if (rays_.size() < n) rays_.resize(n);
  depth_points_.resize(n);
  depth_hit_.resize(n);
  const Eigen::Matrix3f R = camera.T_world_cam.linear().cast<float>();
  const Eigen::Vector3f o = camera.T_world_cam.translation().cast<float>();
  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      init_ray(&rays_[static_cast<size_t>(v) * W + u], o, R * direction(u, v), 0.0f,
               std::numeric_limits<float>::infinity());
    }
  }
  scene.cast_stream(rays_.data(), n);
  for (size_t i = 0; i < n; ++i) {
    const RTCRayHit& rh = rays_[i];
    depth_hit_[i] = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
    depth_points_[i] = o + rh.ray.tfar * Eigen::Vector3f(rh.ray.dir_x, rh.ray.dir_y, rh.ray.dir_z);
  }
}

void MaskRenderer::decal_from_depth_pass(const Camera& camera, const MaskAnchor& anchor, AnchorMask* out) const {
  const int W = camera.intrinsics.width, H = camera.intrinsics.height;
  reset_mask(cv::Rect(0, 0, W, H), out);
  const Eigen::Vector3f c = anchor.p_world.cast<float>();
  const float r2 = static_cast<float>(anchor.radius_m * anchor.radius_m);
  BoxAccumulator box;
  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      const size_t i = static_cast<size_t>(v) * W + u;
      if (depth_hit_[i] && (depth_points_[i] - c).squaredNorm() <= r2) {
        out->storage[i] = kMaskVisible;
        box.add(u, v);
      }
    }
  }
  box.write(out);
  const int total = out->pixel_count;
  out->visible_fraction = total > 0 ? 1.0 : 0.0;
}

const AnchorMask* FixedMaskStore::find(const std::string& key) const {
  auto it = masks_.find(key);
  return it == masks_.end() ? nullptr : &it->second;
}

void FixedMaskStore::erase_prefix(const std::string& prefix) {
  for (auto it = masks_.lower_bound(prefix); it != masks_.end() && it->first.compare(0, prefix.size(), prefix) == 0;) {
    it = masks_.erase(it);
  }
}

}  // namespace spacevla::projection
