// RayScene against analytic boxes and spheres.
#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include "spacevla/projection/ray_scene.hpp"
#include "test_geometry.hpp"

namespace spacevla::projection {
namespace {

using testing::make_box;
using testing::make_icosphere;
using testing::random_pose;
using testing::random_unit;
using testing::share;
using testing::uniform;

// The six faces of the box [lo, hi]: outward normal and a point generator on the face.
struct Face {
  int axis;
  double sign;
};
const Face kFaces[6] = {{0, -1}, {0, 1}, {1, -1}, {1, 1}, {2, -1}, {2, 1}};

TEST(RayScene, TestMeshesAreClosedAndOutward) {
  // Sanity of the generated test geometry: signed volume equals the analytic volume (counter-clockwise
  // from outside gives a positive volume).
  auto volume = [](const TriMesh& m) {
    double v6 = 0;
    for (const auto& t : m.triangles)
      v6 += m.vertices[t[0]].cast<double>().dot(m.vertices[t[1]].cast<double>().cross(m.vertices[t[2]].cast<double>()));
    return v6 / 6.0;
  };
  EXPECT_NEAR(volume(make_box(Eigen::Vector3f(-1, -2, -3), Eigen::Vector3f(1, 2, 3))), 48.0, 1e-9);
  const TriMesh s = make_icosphere(1.0f, 3);
  EXPECT_EQ(s.triangles.size(), 1280u);
  EXPECT_EQ(s.vertices.size(), 642u);
  const double v = volume(s);
  EXPECT_GT(v, 0.98 * 4.0 / 3.0 * M_PI);
  EXPECT_LT(v, 4.0 / 3.0 * M_PI);
  for (const auto& p : s.vertices) EXPECT_NEAR(p.norm(), 1.0, 1e-6);
}

TEST(RayScene, BoxHitsAtTheAnalyticDistanceWithTheFaceNormal) {
  std::mt19937_64 rng(42);
  const Vector3d lo(-0.15, -0.05, -0.1), hi(0.1, 0.2, 0.05);
  RayScene scene;
  const Isometry3d T_world_box = random_pose(rng, 1.0);
  const int idx = scene.add_object("box", share(make_box(lo.cast<float>(), hi.cast<float>())), T_world_box);
  scene.commit();
  EXPECT_EQ(idx, 0);
  int checked = 0;
  for (int i = 0; i < 3000; ++i) {
    const Face face = kFaces[i % 6];
    // A point on the face, inset from its edges.
    Vector3d p_obj;
    for (int k = 0; k < 3; ++k) p_obj[k] = lo[k] + uniform(rng, 0.02, 0.98) * (hi[k] - lo[k]);
    p_obj[face.axis] = face.sign > 0 ? hi[face.axis] : lo[face.axis];
    const Vector3d n_obj = face.sign * Vector3d::Unit(face.axis);
    // A direction entering through that face, up to ~70 degrees from the inward normal.
    Vector3d d_obj = random_unit(rng);
    if (d_obj.dot(n_obj) > 0) d_obj = -d_obj;
    if (-d_obj.dot(n_obj) < 0.35) continue;
    const double s = uniform(rng, 0.05, 2.0);
    const Vector3d p_world = T_world_box * p_obj;
    const Vector3d dir = T_world_box.linear() * d_obj;
    const Vector3d origin = p_world - s * dir;
    const RayHit hit = scene.cast(origin, dir);
    ASSERT_TRUE(hit.hit) << "ray " << i;
    EXPECT_EQ(hit.object_index, idx);
    EXPECT_NEAR(hit.distance, s, 1e-5) << "ray " << i;
    EXPECT_LT((hit.p_world - p_world).norm(), 1e-5);
    EXPECT_LT((hit.p_object - p_obj).norm(), 1e-5);
    EXPECT_LT((hit.n_world - T_world_box.linear() * n_obj).norm(), 1e-5) << "ray " << i << " face axis "
                                                                       << face.axis << " sign " << face.sign;
    EXPECT_NEAR(hit.n_world.norm(), 1.0, 1e-9);
    ++checked;
  }
  EXPECT_GT(checked, 1500);
}

// Rays aimed exactly at shared edges and vertices (where an authoring ray at a mesh's own
// affordance point lands) must not slip between the triangles: watertight traversal.
TEST(RayScene, RaysThroughEdgesAndVerticesDoNotSlipThrough) {
  std::mt19937_64 rng(7);
  const Vector3d lo(-0.1, -0.1, -0.1), hi(0.1, 0.1, 0.1);
  RayScene scene;
  scene.add_object("box", share(make_box(lo.cast<float>(), hi.cast<float>())), Isometry3d::Identity());
  scene.commit();
  int misses = 0, tried = 0;
  for (int i = 0; i < 4000; ++i) {
    // A point on an edge of the box (two coordinates at a bound), or a corner (three).
    Vector3d p;
    for (int k = 0; k < 3; ++k) p[k] = uniform(rng, lo[k], hi[k]);
    const int free_axis = i % 4 == 3 ? -1 : i % 3;
    for (int k = 0; k < 3; ++k) {
      if (k != free_axis) p[k] = (rng() & 1) ? hi[k] : lo[k];
    }
    // Enter towards the box centre, from a random distance, jittered direction.
    Vector3d dir = (-p).normalized() + 0.3 * random_unit(rng);
    dir.normalize();
    if (dir.dot(-p.normalized()) < 0.8) continue;
    const double s = uniform(rng, 0.1, 1.0);
    // Float-exact: the hit test runs in float, so aim with float-representable numbers.
    const Vector3d origin = (p - s * dir).cast<float>().cast<double>();
    const RayHit hit = scene.cast(origin, (p - origin).normalized());
    ++tried;
    if (!hit.hit || std::abs(hit.distance - (p - origin).norm()) > 1e-4) ++misses;
  }
  EXPECT_GT(tried, 1000);
  EXPECT_EQ(misses, 0) << misses << " of " << tried << " rays through edges or corners slipped through";
}

TEST(RayScene, RaysFromInsideHitTheFarFaceWithNormalTowardsTheOrigin) {
  std::mt19937_64 rng(43);
  RayScene scene;
  const Isometry3d T = random_pose(rng, 1.0);
  scene.add_object("box", share(make_box(Eigen::Vector3f(-0.5f, -0.5f, -0.5f), Eigen::Vector3f(0.5f, 0.5f, 0.5f))), T);
  scene.commit();
  for (int i = 0; i < 200; ++i) {
    const Vector3d o_obj(uniform(rng, -0.4, 0.4), uniform(rng, -0.4, 0.4), uniform(rng, -0.4, 0.4));
    const Vector3d d_obj = random_unit(rng);
    const double t_exit = testing::ray_box(o_obj, d_obj, Isometry3d::Identity(), Vector3d::Constant(-0.5),
                                           Vector3d::Constant(0.5));
    // ray_box returns 0 for an inside origin; the exit is the far slab.
    ASSERT_EQ(t_exit, 0.0);
    double t_far = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k) {
      if (d_obj[k] > 0) t_far = std::min(t_far, (0.5 - o_obj[k]) / d_obj[k]);
      if (d_obj[k] < 0) t_far = std::min(t_far, (-0.5 - o_obj[k]) / d_obj[k]);
    }
    const RayHit hit = scene.cast(T * o_obj, T.linear() * d_obj);
    ASSERT_TRUE(hit.hit);
    EXPECT_NEAR(hit.distance, t_far, 1e-5);
    EXPECT_LT(hit.n_world.dot(T.linear() * d_obj), 0.0);  // faces the ray origin
  }
}

TEST(RayScene, SphereHitWithinTessellationError) {
  std::mt19937_64 rng(44);
  const double R = 0.3;
  const TriMesh sphere = make_icosphere(static_cast<float>(R), 3);
  const double r_in = testing::min_face_plane_distance(sphere);  // every face lies between r_in and R
  ASSERT_GT(r_in, 0.99 * R);
  RayScene scene;
  const Vector3d centre(0.4, -0.2, 0.9);
  scene.add_object("ball", share(sphere), make_pose(centre, testing::random_rotation(rng)));
  scene.commit();
  int hits = 0;
  for (int i = 0; i < 2000; ++i) {
    const Vector3d origin = centre + random_unit(rng) * uniform(rng, 0.5, 3.0);
    // Aim at a random point well inside the inner sphere so the ray certainly hits.
    const Vector3d aim = centre + random_unit(rng) * uniform(rng, 0.0, 0.9 * r_in);
    const Vector3d dir = (aim - origin).normalized();
    const double t_outer = testing::ray_sphere(origin, dir, centre, R);
    const double t_inner = testing::ray_sphere(origin, dir, centre, r_in);
    const RayHit hit = scene.cast(origin, dir);
    ASSERT_TRUE(hit.hit);
    EXPECT_GE(hit.distance, t_outer - 1e-5) << i;
    EXPECT_LE(hit.distance, t_inner + 1e-5) << i;
    const double rho = (hit.p_world - centre).norm();
    EXPECT_GE(rho, r_in - 1e-5);
    EXPECT_LE(rho, R + 1e-5);
    // The normal is a face normal: close to radial (within the facet angle), facing the origin.
    EXPECT_GT(hit.n_world.dot((hit.p_world - centre).normalized()), std::cos(0.1));
    EXPECT_LT(hit.n_world.dot(dir), 0.0);
    ++hits;
  }
  // Rays that miss the outer sphere miss the mesh.
  for (int i = 0; i < 500; ++i) {
    const Vector3d origin = centre + random_unit(rng) * 2.0;
    const Vector3d dir = random_unit(rng);
    if (testing::ray_sphere(origin, dir, centre, R + 1e-4) < std::numeric_limits<double>::infinity()) continue;
    EXPECT_FALSE(scene.cast(origin, dir).hit);
  }
  EXPECT_EQ(hits, 2000);
}

TEST(RayScene, InstancesShareAMeshAndMoveOnCommit) {
  const auto box = share(make_box(Eigen::Vector3f(-0.1f, -0.1f, -0.1f), Eigen::Vector3f(0.1f, 0.1f, 0.1f)));
  RayScene scene;
  const int a = scene.add_object("a", box, make_pose(Vector3d(0, 0, 1), Quaterniond::Identity()));
  const int b = scene.add_object("b", box, make_pose(Vector3d(0.5, 0, 2), Quaterniond::Identity()));
  scene.commit();
  EXPECT_EQ(scene.object_count(), 2);
  EXPECT_EQ(&scene.mesh(a), &scene.mesh(b));
  EXPECT_EQ(&scene.mesh(a), box.get());
  EXPECT_EQ(scene.object_id(b), "b");
  EXPECT_EQ(scene.find("a"), a);
  EXPECT_EQ(scene.find("b"), b);
  EXPECT_EQ(scene.find("c"), -1);

  const Vector3d down_z = Vector3d::UnitZ();
  RayHit h = scene.cast(Vector3d(0, 0, 0), down_z);
  ASSERT_TRUE(h.hit);
  EXPECT_EQ(h.object_index, a);
  EXPECT_NEAR(h.distance, 0.9, 1e-6);
  EXPECT_LT((h.p_object - Vector3d(0, 0, -0.1)).norm(), 1e-6);
  EXPECT_LT((h.n_world + Vector3d::UnitZ()).norm(), 1e-6);
  h = scene.cast(Vector3d(0.5, 0, 0), down_z);
  ASSERT_TRUE(h.hit);
  EXPECT_EQ(h.object_index, b);
  EXPECT_NEAR(h.distance, 1.9, 1e-6);

  // Move "a" sideways and rotate it; nothing changes until commit.
  const Isometry3d moved = make_pose(Vector3d(-0.5, 0.0, 1.5), Quaterniond(Eigen::AngleAxisd(M_PI / 4, Vector3d::UnitZ())));
  scene.set_pose(a, moved);
  EXPECT_TRUE(scene.pose(a).isApprox(moved));
  scene.commit();
  EXPECT_FALSE(scene.cast(Vector3d(0, 0, 0), down_z).hit);
  h = scene.cast(Vector3d(-0.5, 0, 0), down_z);
  ASSERT_TRUE(h.hit);
  EXPECT_EQ(h.object_index, a);
  EXPECT_NEAR(h.distance, 1.4, 1e-6);
  // A side face of the rotated box: its normal is rotated 45 degrees about z.
  h = scene.cast(Vector3d(-0.5 + 1.0, 1.0, 1.5), Vector3d(-1, -1, 0).normalized());
  ASSERT_TRUE(h.hit);
  EXPECT_NEAR(h.distance, std::sqrt(2.0) - 0.1, 1e-6);
  EXPECT_LT((h.n_world - Vector3d(1, 1, 0).normalized()).norm(), 1e-6);
  EXPECT_LT((h.p_object - Vector3d(0.1, 0, 0)).norm(), 1e-6);
  // "b" is untouched.
  h = scene.cast(Vector3d(0.5, 0, 0), down_z);
  ASSERT_TRUE(h.hit);
  EXPECT_EQ(h.object_index, b);

  // Setting the same pose again and committing is harmless.
  scene.set_pose(a, moved);
  scene.commit();
  EXPECT_TRUE(scene.cast(Vector3d(-0.5, 0, 0), down_z).hit);

  // Errors.
  EXPECT_THROW(scene.add_object("a", box, Isometry3d::Identity()), std::invalid_argument);
  EXPECT_THROW(scene.add_object("d", nullptr, Isometry3d::Identity()), std::invalid_argument);
  EXPECT_THROW(scene.set_pose(7, Isometry3d::Identity()), std::out_of_range);
}

TEST(RayScene, MissesAndRayInterval) {
  RayScene scene;
  scene.add_object("box", share(make_box(Eigen::Vector3f(-0.1f, -0.1f, -0.1f), Eigen::Vector3f(0.1f, 0.1f, 0.1f))),
                   make_pose(Vector3d(0, 0, 1), Quaterniond::Identity()));
  scene.commit();
  RayHit h = scene.cast(Vector3d(0, 0, 0), -Vector3d::UnitZ());  // away from the box
  EXPECT_FALSE(h.hit);
  EXPECT_EQ(h.object_index, -1);
  EXPECT_FALSE(scene.cast(Vector3d(0.2, 0, 0), Vector3d::UnitZ()).hit);  // beside it
  // t_far short of the box: miss; t_near past the front face: the back face.
  EXPECT_FALSE(scene.cast(Vector3d(0, 0, 0), Vector3d::UnitZ(), 0.0, 0.85).hit);
  h = scene.cast(Vector3d(0, 0, 0), Vector3d::UnitZ(), 0.95);
  ASSERT_TRUE(h.hit);
  EXPECT_NEAR(h.distance, 1.1, 1e-6);
  EXPECT_LT((h.n_world + Vector3d::UnitZ()).norm(), 1e-6);  // flipped to face the origin
  // An empty scene: every ray misses.
  RayScene empty;
  empty.commit();
  EXPECT_FALSE(empty.cast(Vector3d::Zero(), Vector3d::UnitX()).hit);
}

TEST(RayScene, StreamAgreesWithSingleRays) {
  std::mt19937_64 rng(45);
  RayScene scene;
  scene.add_object("ball", share(make_icosphere(0.2f, 2)), make_pose(Vector3d(0, 0, 1), Quaterniond::Identity()));
  scene.add_object("box", share(make_box(Eigen::Vector3f(-0.3f, -0.3f, -0.01f), Eigen::Vector3f(0.3f, 0.3f, 0.01f))),
                   make_pose(Vector3d(0.1, 0, 1.4), Quaterniond(Eigen::AngleAxisd(0.3, Vector3d::UnitX()))));
  scene.commit();
  std::vector<RTCRayHit> rays(500);
  std::vector<Vector3d> dirs;
  for (auto& rh : rays) {
    const Vector3d d = (Vector3d(uniform(rng, -0.4, 0.4), uniform(rng, -0.4, 0.4), 1.0)).normalized();
    dirs.push_back(d);
    std::memset(&rh, 0, sizeof rh);
    rh.ray.dir_x = static_cast<float>(d.x());
    rh.ray.dir_y = static_cast<float>(d.y());
    rh.ray.dir_z = static_cast<float>(d.z());
    rh.ray.tfar = std::numeric_limits<float>::infinity();
    rh.ray.mask = 0xFFFFFFFFu;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  }
  scene.cast_stream(rays.data(), rays.size());
  int n_hits = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    const RayHit a = scene.describe(rays[i]);
    const RayHit b = scene.cast(Vector3d::Zero(), dirs[i].cast<float>().cast<double>());
    ASSERT_EQ(a.hit, b.hit);
    if (!a.hit) continue;
    ++n_hits;
    EXPECT_EQ(a.object_index, b.object_index);
    EXPECT_NEAR(a.distance, b.distance, 1e-6);
    EXPECT_LT((a.n_world - b.n_world).norm(), 1e-6);
    EXPECT_LT((a.p_object - b.p_object).norm(), 1e-6);
  }
  EXPECT_GT(n_hits, 100);
}

TEST(RayScene, Packet16AgreesWithSingleRays) {
  std::mt19937_64 rng(46);
  RayScene scene;
  scene.add_object("ball", share(make_icosphere(0.2f, 2)), make_pose(Vector3d(0, 0, 1), Quaterniond::Identity()));
  scene.add_object("box", share(make_box(Eigen::Vector3f(-0.3f, -0.3f, -0.01f), Eigen::Vector3f(0.3f, 0.3f, 0.01f))),
                   make_pose(Vector3d(0.1, 0, 1.4), Quaterniond(Eigen::AngleAxisd(0.3, Vector3d::UnitX()))));
  scene.commit();
  int n_hits = 0;
  for (int trial = 0; trial < 40; ++trial) {
    alignas(64) RTCRayHit16 packet;
    alignas(64) int valid[16];
    Vector3d dirs[16];
    const Vector3d origin(uniform(rng, -0.1, 0.1), uniform(rng, -0.1, 0.1), 0.0);
    for (int l = 0; l < 16; ++l) {
      dirs[l] = Vector3d(uniform(rng, -0.4, 0.4), uniform(rng, -0.4, 0.4), 1.0).normalized().cast<float>().cast<double>();
      valid[l] = (l + trial) % 5 == 0 ? 0 : -1;  // some lanes off
      packet.ray.org_x[l] = static_cast<float>(origin.x());
      packet.ray.org_y[l] = static_cast<float>(origin.y());
      packet.ray.org_z[l] = static_cast<float>(origin.z());
      packet.ray.dir_x[l] = static_cast<float>(dirs[l].x());
      packet.ray.dir_y[l] = static_cast<float>(dirs[l].y());
      packet.ray.dir_z[l] = static_cast<float>(dirs[l].z());
      packet.ray.tnear[l] = 0.0f;
      packet.ray.tfar[l] = std::numeric_limits<float>::infinity();
      packet.ray.time[l] = 0.0f;
      packet.ray.mask[l] = 0xFFFFFFFFu;
      packet.ray.id[l] = 0;
      packet.ray.flags[l] = 0;
      packet.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID;
      packet.hit.instID[0][l] = RTC_INVALID_GEOMETRY_ID;
    }
    scene.cast_packet16(valid, &packet);
    for (int l = 0; l < 16; ++l) {
      // Inactive lanes: Embree documents their hit data as unchanged, but Debian's Embree 3.13 on a CPU
      // without AVX-512 (16-wide packets emulated, e.g. an AVX2 AMD EPYC) writes geomID 0 into them.
      // Callers (anchor_mask.cpp) test the valid mask before the hit, so nothing is asserted there.
      if (!valid[l]) continue;
      const RayHit single = scene.cast(origin.cast<float>().cast<double>(), dirs[l]);
      const bool hit = packet.hit.geomID[l] != RTC_INVALID_GEOMETRY_ID;
      ASSERT_EQ(hit, single.hit) << "trial " << trial << " lane " << l;
      if (!hit) continue;
      ++n_hits;
      EXPECT_EQ(static_cast<int>(packet.hit.instID[0][l]), single.object_index);
      EXPECT_NEAR(packet.ray.tfar[l], single.distance, 1e-6);
    }
  }
  EXPECT_GT(n_hits, 100);
}

}  // namespace
}  // namespace spacevla::projection
