// Test-only geometry: meshes generated analytically (box, icosphere, plane), random poses and cameras,
// and exact ray/shape intersections used as ground truth by the projection tests.
#pragma once

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <utility>
#include <vector>

#include "spacevla/projection/camera.hpp"
#include "spacevla/projection/mesh.hpp"
#include "spacevla/projection/pose.hpp"

namespace spacevla::projection::testing {

using Tri = Eigen::Matrix<uint32_t, 3, 1>;

inline void finish_bounds(TriMesh* m) {
  m->bounds.setEmpty();
  for (const auto& v : m->vertices) m->bounds.extend(v);
}

// Axis-aligned box [lo, hi] in its own frame: 8 vertices, 12 triangles wound counter-clockwise seen
// from outside.
inline TriMesh make_box(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
  TriMesh m;
  for (int i = 0; i < 8; ++i) {
    m.vertices.emplace_back((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(), (i & 4) ? hi.z() : lo.z());
  }
  // Each quad (a, b, c, d) is counter-clockwise seen from outside.
  const int quads[6][4] = {
      {0, 2, 3, 1},  // z = lo (normal -z)
      {4, 5, 7, 6},  // z = hi (+z)
      {0, 1, 5, 4},  // y = lo (-y)
      {2, 6, 7, 3},  // y = hi (+y)
      {0, 4, 6, 2},  // x = lo (-x)
      {1, 3, 7, 5},  // x = hi (+x)
  };
  for (const auto& q : quads) {
    m.triangles.emplace_back(q[0], q[1], q[2]);
    m.triangles.emplace_back(q[0], q[2], q[3]);
  }
  finish_bounds(&m);
  return m;
}

inline TriMesh make_box_half(const Eigen::Vector3f& half) { return make_box(-half, half); }

// Square of half side `half` in the z = 0 plane of its frame, normal +z: two triangles.
inline TriMesh make_plane(float half) {
  TriMesh m;
  m.vertices = {{-half, -half, 0}, {half, -half, 0}, {half, half, 0}, {-half, half, 0}};
  m.triangles = {Tri(0, 1, 2), Tri(0, 2, 3)};
  finish_bounds(&m);
  return m;
}

// Icosphere of radius `radius` centred at the origin, `subdivisions` times subdivided (20 * 4^s
// triangles), counter-clockwise seen from outside. Vertices lie on the sphere (to float precision).
inline TriMesh make_icosphere(float radius, int subdivisions) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                                    {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  for (auto& p : v) p.normalize();
  std::vector<Tri> f = {Tri(0, 11, 5), Tri(0, 5, 1),  Tri(0, 1, 7),   Tri(0, 7, 10), Tri(0, 10, 11),
                        Tri(1, 5, 9),  Tri(5, 11, 4), Tri(11, 10, 2), Tri(10, 7, 6), Tri(7, 1, 8),
                        Tri(3, 9, 4),  Tri(3, 4, 2),  Tri(3, 2, 6),   Tri(3, 6, 8),  Tri(3, 8, 9),
                        Tri(4, 9, 5),  Tri(2, 4, 11), Tri(6, 2, 10),  Tri(8, 6, 7),  Tri(9, 8, 1)};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<uint32_t, uint32_t>, uint32_t> mid;
    auto midpoint = [&](uint32_t a, uint32_t b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      const uint32_t idx = static_cast<uint32_t>(v.size() - 1);
      mid.emplace(key, idx);
      return idx;
    };
    std::vector<Tri> next;
    for (const Tri& tri : f) {
      const uint32_t a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]), c = midpoint(tri[2], tri[0]);
      next.emplace_back(tri[0], a, c);
      next.emplace_back(tri[1], b, a);
      next.emplace_back(tri[2], c, b);
      next.emplace_back(a, b, c);
    }
    f.swap(next);
  }
  TriMesh m;
  for (const auto& p : v) m.vertices.push_back((radius * p).cast<float>());
  m.triangles = f;
  finish_bounds(&m);
  return m;
}

// Smallest distance from the origin to the plane of any triangle (the inscribed radius of a convex
// mesh around the origin).
inline double min_face_plane_distance(const TriMesh& m) {
  double best = std::numeric_limits<double>::infinity();
  for (const Tri& t : m.triangles) {
    const Eigen::Vector3d a = m.vertices[t[0]].cast<double>(), b = m.vertices[t[1]].cast<double>(),
                          c = m.vertices[t[2]].cast<double>();
    const Eigen::Vector3d n = (b - a).cross(c - a).normalized();
    best = std::min(best, std::abs(n.dot(a)));
  }
  return best;
}

inline std::shared_ptr<const TriMesh> share(TriMesh m) { return std::make_shared<const TriMesh>(std::move(m)); }

// ---- random helpers ---------------------------------------------------------------------------------
inline double uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

inline Eigen::Quaterniond random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
  return q.normalized();
}

inline Eigen::Vector3d random_unit(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  return Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
}

inline Isometry3d random_pose(std::mt19937_64& rng, double max_translation) {
  return make_pose(Eigen::Vector3d(uniform(rng, -max_translation, max_translation),
                                   uniform(rng, -max_translation, max_translation),
                                   uniform(rng, -max_translation, max_translation)),
                   random_rotation(rng));
}

inline Camera pinhole(int width, int height, double f, const Isometry3d& T_world_cam = Isometry3d::Identity()) {
  Camera cam;
  cam.intrinsics = Intrinsics{width, height, f, f, 0.5 * width - 0.5, 0.5 * height - 0.5};
  cam.T_world_cam = T_world_cam;
  return cam;
}

// True when the camera's distortion is a one-to-one map over the whole image: every pixel's
// undistorted point lies inside the region where the radial map r -> r (1 + k1 r^2 + k2 r^4 + k3 r^6)
// still increases, and maps back onto the pixel. Outside that region no undistortion is meaningful.
inline bool distortion_invertible_over_image(const Camera& cam) {
  const Distortion& d = cam.distortion;
  double r_turn = 10.0;
  for (double r = 0.0; r < 10.0; r += 1e-3) {
    const double r2 = r * r;
    if (1.0 + 3.0 * d.k1 * r2 + 5.0 * d.k2 * r2 * r2 + 7.0 * d.k3 * r2 * r2 * r2 <= 0.05) {
      r_turn = r;
      break;
    }
  }
  for (int v = 0; v < cam.intrinsics.height; ++v) {
    for (int u = 0; u < cam.intrinsics.width; ++u) {
      const Vector2d xy = cam.normalized_from_pixel(Vector2d(u, v));
      if (!xy.allFinite() || xy.norm() > 0.95 * r_turn) return false;
      if ((cam.pixel_from_normalized(xy) - Vector2d(u, v)).norm() > 1e-6) return false;
    }
  }
  return true;
}

// ---- exact intersections (double precision ground truth) ----------------------------------------------
// Ray o + t d with the plane through p with normal n: t, or +inf when parallel / behind.
inline double ray_plane(const Vector3d& o, const Vector3d& d, const Vector3d& p, const Vector3d& n) {
  const double dn = d.dot(n);
  if (std::abs(dn) < 1e-15) return std::numeric_limits<double>::infinity();
  const double t = (p - o).dot(n) / dn;
  return t > 0 ? t : std::numeric_limits<double>::infinity();
}

// Ray with an oriented box (frame T_world_box, extents [lo, hi] in that frame), slab method: the first
// t >= 0 where the ray is inside the box, or +inf when it misses.
inline double ray_box(const Vector3d& o_world, const Vector3d& d_world, const Isometry3d& T_world_box,
                      const Vector3d& lo, const Vector3d& hi) {
  const Isometry3d T_box_world = T_world_box.inverse();
  const Vector3d o = T_box_world * o_world;
  const Vector3d d = T_box_world.linear() * d_world;
  double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-15) {
      if (o[k] < lo[k] || o[k] > hi[k]) return std::numeric_limits<double>::infinity();
      continue;
    }
    double ta = (lo[k] - o[k]) / d[k], tb = (hi[k] - o[k]) / d[k];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return std::numeric_limits<double>::infinity();
  }
  return t0;
}

// Ray with a sphere: nearest t > 0, or +inf.
inline double ray_sphere(const Vector3d& o, const Vector3d& d, const Vector3d& c, double r) {
  const Vector3d oc = o - c;
  const double b = oc.dot(d);
  const double disc = b * b - (oc.squaredNorm() - r * r);
  if (disc < 0) return std::numeric_limits<double>::infinity();
  const double s = std::sqrt(disc);
  if (-b - s > 0) return -b - s;
  if (-b + s > 0) return -b + s;
  return std::numeric_limits<double>::infinity();
}

}  // namespace spacevla::projection::testing
