#include "spacevla/anchor_server/store.hpp"

#include <functional>

namespace spacevla::anchor_server {

StoredPose::StoredPose(const pj::Isometry3d& pose)
    : StoredPose(pose.translation(), pj::to_wxyz(pj::Quaterniond(pose.linear()).normalized())) {}

StoredPose::StoredPose(const pj::Vector3d& translation, const pj::QuatWxyz& rotation)
    : T(pj::make_pose(translation, pj::to_eigen(rotation))), q(rotation) {}

namespace {

constexpr int kSchemaVersion = 1;

constexpr const char* kSchema = R"sql(
CREATE TABLE IF NOT EXISTS scenes (
  scene_id TEXT PRIMARY KEY,
  stage INTEGER NOT NULL,
  created_unix_ms INTEGER NOT NULL,
  seq INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS objects (
  scene_id TEXT NOT NULL REFERENCES scenes(scene_id) ON DELETE CASCADE,
  object_id TEXT NOT NULL,
  seq INTEGER NOT NULL,
  asset TEXT NOT NULL,
  mesh_key TEXT NOT NULL,
  mesh_format TEXT NOT NULL,
  scale REAL NOT NULL,
  tx REAL NOT NULL, ty REAL NOT NULL, tz REAL NOT NULL,
  qw REAL NOT NULL, qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL,
  PRIMARY KEY (scene_id, object_id));
CREATE TABLE IF NOT EXISTS meshes (
  mesh_key TEXT PRIMARY KEY,
  data BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS anchors (
  anchor_id TEXT PRIMARY KEY,
  scene_id TEXT NOT NULL REFERENCES scenes(scene_id) ON DELETE CASCADE,
  kind INTEGER NOT NULL,
  parent_object_id TEXT NOT NULL,
  tx REAL NOT NULL, ty REAL NOT NULL, tz REAL NOT NULL,
  qw REAL NOT NULL, qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL,
  radius_m REAL NOT NULL,
  active INTEGER NOT NULL,
  author TEXT NOT NULL,
  created_unix_ms INTEGER NOT NULL,
  updated_unix_ms INTEGER NOT NULL,
  seq INTEGER NOT NULL);
)sql";

// seq keeps objects in registration order.
constexpr const char* kInsertObject =
    "INSERT INTO objects VALUES (?1, ?2, (SELECT COUNT(*) FROM objects WHERE scene_id = ?1),"
    " ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13)";

// A prepared statement that finalises itself.
class Statement {
 public:
  Statement(sqlite3* db, const char* sql, const std::function<void(const std::string&)>& fail) : fail_(fail) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) fail_(std::string("prepare: ") + sql);
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement& text(int i, const std::string& s) {
    sqlite3_bind_text(stmt_, i, s.data(), static_cast<int>(s.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Statement& blob(int i, const std::string& s) {
    sqlite3_bind_blob(stmt_, i, s.data(), static_cast<int>(s.size()), SQLITE_STATIC);
    return *this;
  }
  Statement& real(int i, double v) {
    sqlite3_bind_double(stmt_, i, v);
    return *this;
  }
  Statement& integer(int i, int64_t v) {
    sqlite3_bind_int64(stmt_, i, v);
    return *this;
  }
  // Binds a pose as 7 consecutive columns tx ty tz qw qx qy qz starting at i: the acknowledged
  // quaternion itself (SQLite REALs are IEEE doubles: the same bits come back).
  Statement& pose(int i, const StoredPose& pose) {
    const pj::Vector3d t = pose.T.translation();
    real(i, t.x()).real(i + 1, t.y()).real(i + 2, t.z());
    return real(i + 3, pose.q.qw).real(i + 4, pose.q.qx).real(i + 5, pose.q.qy).real(i + 6, pose.q.qz);
  }
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc != SQLITE_DONE) fail_("step");
    return false;
  }
  void run() {
    step();
    reset();
  }
  void reset() { sqlite3_reset(stmt_); }
  std::string col_text(int i) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, i));
    return p ? std::string(p, static_cast<size_t>(sqlite3_column_bytes(stmt_, i))) : std::string();
  }
  std::string col_blob(int i) const {
    const auto* p = static_cast<const char*>(sqlite3_column_blob(stmt_, i));
    return p ? std::string(p, static_cast<size_t>(sqlite3_column_bytes(stmt_, i))) : std::string();
  }
  double col_real(int i) const { return sqlite3_column_double(stmt_, i); }
  int64_t col_int(int i) const { return sqlite3_column_int64(stmt_, i); }
  StoredPose col_pose(int i) const {
    const pj::QuatWxyz q{col_real(i + 3), col_real(i + 4), col_real(i + 5), col_real(i + 6)};
    return StoredPose(pj::Vector3d(col_real(i), col_real(i + 1), col_real(i + 2)), q);
  }

 private:
  sqlite3_stmt* stmt_ = nullptr;
  std::function<void(const std::string&)> fail_;
};

// Runs `body` inside BEGIN IMMEDIATE ... COMMIT, rolling back on any exception.
template <typename Body>
void transaction(sqlite3* db, const std::function<void(const std::string&)>& fail, Body&& body) {
  if (sqlite3_exec(db, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr) != SQLITE_OK) fail("begin");
  try {
    body();
  } catch (...) {
    sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
    throw;
  }
  if (sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr) != SQLITE_OK) fail("commit");
}

}  // namespace

AnchorStore::AnchorStore(const std::string& path) : path_(path) {
  if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
                      nullptr) != SQLITE_OK) {
    const std::string msg = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw StoreError("anchor store '" + path + "': cannot open: " + msg);
  }
  sqlite3_busy_timeout(db_, 5000);
  try {
    // A truncated or foreign file fails here, before anything is written to it.
    Statement check(db_, "PRAGMA quick_check", [this](const std::string& w) { fail(w); });
    if (!check.step() || check.col_text(0) != "ok") fail("integrity check failed: " + check.col_text(0));
  } catch (const StoreError&) {
    sqlite3_close(db_);
    db_ = nullptr;
    throw;
  }
  exec("PRAGMA journal_mode=WAL");
  exec("PRAGMA synchronous=FULL");
  exec("PRAGMA foreign_keys=ON");
  {
    Statement v(db_, "PRAGMA user_version", [this](const std::string& w) { fail(w); });
    v.step();
    const int64_t version = v.col_int(0);
    if (version != 0 && version != kSchemaVersion) {
      fail("schema version " + std::to_string(version) + " is not " + std::to_string(kSchemaVersion));
    }
  }
  exec(kSchema);
  exec(("PRAGMA user_version=" + std::to_string(kSchemaVersion)).c_str());
}

AnchorStore::~AnchorStore() {
  if (db_) sqlite3_close(db_);
}

void AnchorStore::fail(const std::string& what) const {
  throw StoreError("anchor store '" + path_ + "': " + what + ": " + (db_ ? sqlite3_errmsg(db_) : "closed"));
}

void AnchorStore::exec(const char* sql) const {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    throw StoreError("anchor store '" + path_ + "': " + msg);
  }
}

void AnchorStore::insert_scene(const StoredScene& scene) {
  auto f = [this](const std::string& w) { fail(w); };
  transaction(db_, f, [&] {
    Statement s(db_, "INSERT INTO scenes VALUES (?1, ?2, ?3, (SELECT COALESCE(MAX(seq), 0) + 1 FROM scenes))", f);
    s.text(1, scene.scene_id).integer(2, scene.stage).integer(3, scene.created_unix_ms).run();
    Statement obj(db_, kInsertObject, f);
    for (const StoredObject& o : scene.objects) {
      obj.text(1, o.scene_id).text(2, o.object_id).text(3, o.asset).text(4, o.mesh_key).text(5, o.mesh_format);
      obj.real(6, o.scale).pose(7, o.T_world_object).run();
    }
  });
}

void AnchorStore::insert_object(const StoredObject& o) {
  auto f = [this](const std::string& w) { fail(w); };
  transaction(db_, f, [&] {
    Statement obj(db_, kInsertObject, f);
    obj.text(1, o.scene_id).text(2, o.object_id).text(3, o.asset).text(4, o.mesh_key).text(5, o.mesh_format);
    obj.real(6, o.scale).pose(7, o.T_world_object).run();
  });
}

void AnchorStore::update_object_poses(const std::vector<StoredObject>& objects) {
  auto f = [this](const std::string& w) { fail(w); };
  transaction(db_, f, [&] {
    Statement s(db_, "UPDATE objects SET tx=?3, ty=?4, tz=?5, qw=?6, qx=?7, qy=?8, qz=?9"
                     " WHERE scene_id=?1 AND object_id=?2", f);
    for (const StoredObject& o : objects) s.text(1, o.scene_id).text(2, o.object_id).pose(3, o.T_world_object).run();
  });
}

void AnchorStore::set_stage(const std::string& scene_id, int stage) {
  auto f = [this](const std::string& w) { fail(w); };
  Statement s(db_, "UPDATE scenes SET stage=?2 WHERE scene_id=?1", f);
  s.text(1, scene_id).integer(2, stage).run();
}

void AnchorStore::delete_scene(const std::string& scene_id) {
  auto f = [this](const std::string& w) { fail(w); };
  Statement s(db_, "DELETE FROM scenes WHERE scene_id=?1", f);  // objects and anchors cascade
  s.text(1, scene_id).run();
}

void AnchorStore::put_mesh(const std::string& mesh_key, const std::string& bytes) {
  auto f = [this](const std::string& w) { fail(w); };
  Statement s(db_, "INSERT OR IGNORE INTO meshes VALUES (?1, ?2)", f);
  s.text(1, mesh_key).blob(2, bytes).run();
}

std::string AnchorStore::get_mesh(const std::string& mesh_key) const {
  auto f = [this](const std::string& w) { fail(w); };
  Statement s(db_, "SELECT data FROM meshes WHERE mesh_key=?1", f);
  s.text(1, mesh_key);
  if (!s.step()) fail("mesh '" + mesh_key + "' is missing");
  return s.col_blob(0);
}

void AnchorStore::upsert_anchor(const StoredAnchor& a) {
  auto f = [this](const std::string& w) { fail(w); };
  // seq keeps creation order across updates (REPLACE deletes and re-inserts the row).
  Statement s(db_, "INSERT OR REPLACE INTO anchors VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13,"
                   " ?14, ?15, ?16, COALESCE((SELECT seq FROM anchors WHERE anchor_id = ?1),"
                   " (SELECT COALESCE(MAX(seq), 0) + 1 FROM anchors)))", f);
  s.text(1, a.anchor_id).text(2, a.scene_id).integer(3, a.kind).text(4, a.parent_object_id).pose(5, a.T_parent_anchor);
  s.real(12, a.radius_m).integer(13, a.active ? 1 : 0).text(14, a.author);
  s.integer(15, a.created_unix_ms).integer(16, a.updated_unix_ms).run();
}

void AnchorStore::delete_anchor(const std::string& anchor_id) {
  auto f = [this](const std::string& w) { fail(w); };
  Statement s(db_, "DELETE FROM anchors WHERE anchor_id=?1", f);
  s.text(1, anchor_id).run();
}

std::vector<StoredScene> AnchorStore::load_scenes() const {
  auto f = [this](const std::string& w) { fail(w); };
  std::vector<StoredScene> scenes;
  Statement s(db_, "SELECT scene_id, stage, created_unix_ms FROM scenes ORDER BY seq", f);
  while (s.step()) scenes.push_back(StoredScene{s.col_text(0), static_cast<int>(s.col_int(1)), s.col_int(2), {}});
  Statement o(db_, "SELECT object_id, asset, mesh_key, mesh_format, scale, tx, ty, tz, qw, qx, qy, qz"
                   " FROM objects WHERE scene_id=?1 ORDER BY seq", f);
  for (StoredScene& scene : scenes) {
    o.text(1, scene.scene_id);
    while (o.step()) {
      scene.objects.push_back(StoredObject{scene.scene_id, o.col_text(0), o.col_text(1), o.col_text(2),
                                           o.col_text(3), o.col_real(4), o.col_pose(5)});
    }
    o.reset();
  }
  return scenes;
}

std::vector<StoredAnchor> AnchorStore::load_anchors() const {
  auto f = [this](const std::string& w) { fail(w); };
  std::vector<StoredAnchor> anchors;
  Statement s(db_, "SELECT anchor_id, scene_id, kind, parent_object_id, tx, ty, tz, qw, qx, qy, qz, radius_m,"
                   " active, author, created_unix_ms, updated_unix_ms FROM anchors ORDER BY seq", f);
  while (s.step()) {
    StoredAnchor a;
    a.anchor_id = s.col_text(0);
    a.scene_id = s.col_text(1);
    a.kind = static_cast<int>(s.col_int(2));
    a.parent_object_id = s.col_text(3);
    a.T_parent_anchor = s.col_pose(4);
    a.radius_m = s.col_real(11);
    a.active = s.col_int(12) != 0;
    a.author = s.col_text(13);
    a.created_unix_ms = s.col_int(14);
    a.updated_unix_ms = s.col_int(15);
    anchors.push_back(std::move(a));
  }
  return anchors;
}

}  // namespace spacevla::anchor_server
