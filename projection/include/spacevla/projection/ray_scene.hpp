// An Embree ray scene: one instance per object over a shared per-mesh scene. Moving objects only
// updates instance transforms, so a per-step commit rebuilds just the (tiny) top level.
//
// Thread safety: casts on a committed scene may run concurrently; add_object, set_pose and commit
// need exclusive access (the anchor server holds a per-scene mutex).
#pragma once

#include <embree3/rtcore.h>

#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "spacevla/projection/mesh.hpp"
#include "spacevla/projection/pose.hpp"

namespace spacevla::projection {

struct RayHit {
  bool hit = false;
  int object_index = -1;    // index returned by add_object
  double distance = 0;      // along the unit ray direction, metres
  Vector3d p_world = Vector3d::Zero();
  Vector3d n_world = Vector3d::Zero();   // unit geometric normal, flipped to face the ray origin
  Vector3d p_object = Vector3d::Zero();  // hit point in the object's frame
};

class RayScene {
 public:
  RayScene();
  ~RayScene();
  RayScene(const RayScene&) = delete;
  RayScene& operator=(const RayScene&) = delete;

  // Adds an object; returns its index (also the Embree instance geometry id). Call commit() after.
  int add_object(const std::string& object_id, std::shared_ptr<const TriMesh> mesh, const Isometry3d& T_world_object);
  void set_pose(int index, const Isometry3d& T_world_object);
  // Recommits changed instances and the top level. Cheap when only poses changed.
  void commit();

  int object_count() const { return static_cast<int>(objects_.size()); }
  int find(const std::string& object_id) const;  // -1 when unknown
  const std::string& object_id(int index) const { return objects_[index].id; }
  const Isometry3d& pose(int index) const { return objects_[index].T_world_object; }
  const TriMesh& mesh(int index) const { return *objects_[index].mesh; }

  // First hit of the ray origin + t * direction for t in [t_near, t_far]; `direction` must be unit.
  RayHit cast(const Vector3d& origin, const Vector3d& direction, double t_near = 0.0,
              double t_far = std::numeric_limits<double>::infinity()) const;
  // Traces `count` prepared rays as one coherent stream (Embree packetises them internally).
  void cast_stream(RTCRayHit* rays, size_t count) const;
  // Traces one 16-wide packet; lanes with valid[i] == 0 are ignored. `packet` must be 64-byte aligned.
  void cast_packet16(const int* valid, RTCRayHit16* packet) const;
  // Completes a stream hit (normal, object-frame point) the same way cast() does.
  RayHit describe(const RTCRayHit& ray) const;

  RTCScene top_level() const { return top_; }

 private:
  struct Object {
    std::string id;
    std::shared_ptr<const TriMesh> mesh;
    Isometry3d T_world_object;
    RTCGeometry instance = nullptr;
    bool dirty = true;
  };
  RTCScene mesh_scene(const std::shared_ptr<const TriMesh>& mesh);
  // Throws std::runtime_error with the message Embree's error callback recorded, if an Embree call
  // since the last check failed (the callback itself must not throw through Embree's frames).
  void check_device(const char* what);
  static void on_device_error(void* self, RTCError code, const char* message);

  RTCDevice device_ = nullptr;
  std::string device_error_;  // set by on_device_error
  RTCScene top_ = nullptr;
  std::vector<Object> objects_;
  std::unordered_map<const TriMesh*, RTCScene> mesh_scenes_;
  std::unordered_map<std::string, int> index_by_id_;
  bool top_dirty_ = true;
};

}  // namespace spacevla::projection
