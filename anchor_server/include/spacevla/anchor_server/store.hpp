// Durable storage of scenes, objects, uploaded meshes and anchors in one SQLite file (WAL journal,
// synchronous=FULL): a write that returned has reached the disk and survives kill -9 or power loss.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "spacevla/projection/pose.hpp"

namespace spacevla::anchor_server {

namespace pj = spacevla::projection;

// Thrown when the database cannot be opened, is not a SpaceVLA store, or is damaged (truncated files
// included); what() names the file and the SQLite error.
class StoreError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A pose as acknowledged to clients. The quaternion is kept as it was sent back and stored, and T is
// rebuilt from it, so a client reads the same numbers before and after a restart (re-deriving the
// quaternion from a rotation matrix changes its last bits).
struct StoredPose {
  pj::Isometry3d T = pj::Isometry3d::Identity();
  pj::QuatWxyz q;
  StoredPose() = default;
  explicit StoredPose(const pj::Isometry3d& pose);  // q: pose's normalised rotation; T rebuilt from it
  StoredPose(const pj::Vector3d& translation, const pj::QuatWxyz& rotation);
};

struct StoredObject {
  std::string scene_id;
  std::string object_id;
  std::string asset;        // asset name, or empty when uploaded
  std::string mesh_key;     // key into the meshes table when uploaded
  std::string mesh_format;  // file extension of the uploaded mesh
  double scale = 1.0;
  StoredPose T_world_object;
};

struct StoredScene {
  std::string scene_id;
  int stage = 1;            // spacevla.v1.TaskStage value
  int64_t created_unix_ms = 0;
  std::vector<StoredObject> objects;  // in registration order
};

struct StoredAnchor {
  std::string anchor_id;
  std::string scene_id;
  int kind = 0;             // spacevla.v1.AnchorKind value
  std::string parent_object_id;
  StoredPose T_parent_anchor;
  double radius_m = 0.02;
  bool active = true;
  std::string author;
  int64_t created_unix_ms = 0;
  int64_t updated_unix_ms = 0;
};

class AnchorStore {
 public:
  // Opens (creating when absent) the store at `path`; ":memory:" for a throwaway store.
  explicit AnchorStore(const std::string& path);
  ~AnchorStore();
  AnchorStore(const AnchorStore&) = delete;
  AnchorStore& operator=(const AnchorStore&) = delete;

  // Each call is one transaction: all of it is stored, or nothing.
  void insert_scene(const StoredScene& scene);
  void insert_object(const StoredObject& object);
  void update_object_poses(const std::vector<StoredObject>& objects);
  void set_stage(const std::string& scene_id, int stage);
  void delete_scene(const std::string& scene_id);  // with its objects and anchors
  void put_mesh(const std::string& mesh_key, const std::string& bytes);
  std::string get_mesh(const std::string& mesh_key) const;  // throws StoreError when missing
  void upsert_anchor(const StoredAnchor& anchor);
  void delete_anchor(const std::string& anchor_id);

  std::vector<StoredScene> load_scenes() const;  // with their objects
  std::vector<StoredAnchor> load_anchors() const;

  const std::string& path() const { return path_; }

 private:
  void exec(const char* sql) const;
  [[noreturn]] void fail(const std::string& what) const;

  std::string path_;
  sqlite3* db_ = nullptr;
};

}  // namespace spacevla::anchor_server
