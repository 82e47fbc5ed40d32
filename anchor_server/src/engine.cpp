#include "spacevla/anchor_server/engine.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <random>
#include <sstream>
#include <tuple>

#include "spacevla/projection/anchor_mask.hpp"
#include "spacevla/projection/image_io.hpp"
#include "spacevla/projection/overlay.hpp"
#include "spacevla/projection/ray_scene.hpp"
#include "spacevla/wire/convert.hpp"

namespace spacevla::anchor_server {

namespace pj = spacevla::projection;
using grpc::Status;
using grpc::StatusCode;

namespace {

constexpr size_t kMaxAuthorLength = 256;
// Object scales: below 1 mm per metre a mesh collapses into float noise; above 1000 it is absurd.
constexpr double kMinScale = 1e-3, kMaxScale = 1e3;
// Uploads: the formats whose headers mesh loading checks before parsing (projection/mesh.hpp).
const char* const kMeshFormats[] = {"obj", "stl", "ply", "gltf", "glb", "off"};

Status invalid(const std::string& msg) { return Status(StatusCode::INVALID_ARGUMENT, msg); }
Status not_found(const std::string& msg) { return Status(StatusCode::NOT_FOUND, msg); }

int64_t now_unix_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

// Ids travel in file names, logs and SQL: keep them boring.
std::string check_id(const std::string& id, const std::string& field) {
  if (id.empty() || id.size() > 64) return field + ": must be 1 to 64 characters, got " + std::to_string(id.size());
  for (char c : id) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.')) {
      return field + ": " + wire::quoted(id) + " may only contain letters, digits, '_', '-' and '.'";
    }
  }
  return {};
}

// Names one run of the engine; stream ids start with it, so a resume token from an earlier run (or
// another server) is recognised as foreign and answered with a fresh snapshot.
std::string new_incarnation() {
  std::random_device rd;
  std::ostringstream id;
  id << std::hex << std::setw(8) << std::setfill('0') << rd() << std::setw(8) << rd();
  return id.str();
}

std::string new_anchor_id() {
  static std::mutex mutex;
  static std::mt19937_64 rng{std::random_device{}()};
  std::lock_guard<std::mutex> lock(mutex);
  std::ostringstream id;
  id << "anc_" << std::hex << std::setw(12) << std::setfill('0') << (rng() & 0xFFFFFFFFFFFFull);
  return id.str();
}

v1::TaskStage stage_or_default(v1::TaskStage s) { return s == v1::TASK_STAGE_UNSPECIFIED ? v1::PRE_GRASP : s; }

}  // namespace

// ---------------------------------------------------------------------------------------------------
// Per-scene state. Everything in it is guarded by `mutex`.
struct AnchorEngine::SceneState {
  std::mutex mutex;
  bool deleted = false;                // set by DeleteScene; holders of a stale pointer must stop
  std::string scene_id;
  v1::TaskStage stage = v1::PRE_GRASP;
  std::vector<StoredObject> objects;   // index = RayScene object index; T_world_object is the stored pose
  pj::RayScene rays;                   // poses as of the last call (stored or per-call overrides)
  std::vector<StoredAnchor> anchors;   // creation order: listings and masks keep it
  std::shared_ptr<EventJournal> journal;  // appended under `mutex`: its order is the commit order
  // Reused by RenderMasks: no per-step allocation of mask or frame buffers.
  pj::MaskRenderer renderer;
  pj::AnchorMask mask;
  pj::FixedMaskStore fixed;
  std::vector<uint32_t> runs;
  cv::Mat3b frame;
  std::vector<float> depth_m;  // the request's observed depth, validated

  int index(const std::string& object_id) const { return rays.find(object_id); }

  StoredAnchor* find_anchor(const std::string& anchor_id) {
    for (StoredAnchor& a : anchors) {
      if (a.anchor_id == anchor_id) return &a;
    }
    return nullptr;
  }

  bool drawn(const StoredAnchor& a) const {
    return a.active && !(a.kind == v1::GRASP && stage == v1::POST_GRASP);
  }

  // World pose of an anchor's parent at the poses currently in `rays`.
  pj::Isometry3d T_world_parent(const StoredAnchor& a) const {
    if (a.parent_object_id.empty()) return pj::Isometry3d::Identity();
    const int i = index(a.parent_object_id);
    return i < 0 ? pj::Isometry3d::Identity() : rays.pose(i);
  }

  // Puts every object at its stored pose, overridden by `overrides` (this call only), and commits.
  Status apply_poses(const google::protobuf::RepeatedPtrField<v1::ObjectState>& overrides) {
    std::vector<pj::Isometry3d> poses(objects.size());
    for (size_t i = 0; i < objects.size(); ++i) poses[i] = objects[i].T_world_object.T;
    for (int k = 0; k < overrides.size(); ++k) {
      const std::string field = "object_poses[" + std::to_string(k) + "]";
      const int i = index(overrides[k].object_id());
      if (i < 0) {
        return not_found(field + ".object_id: no object " + wire::quoted(overrides[k].object_id()) + " in scene " +
                         wire::quoted(scene_id));
      }
      if (std::string err = wire::from_proto(overrides[k].t_world_object(), field + ".T_world_object", &poses[i]);
          !err.empty()) {
        return invalid(err);
      }
    }
    for (size_t i = 0; i < objects.size(); ++i) rays.set_pose(static_cast<int>(i), poses[i]);
    rays.commit();
    return Status::OK;
  }

  void to_proto(const StoredAnchor& a, v1::Anchor* out) const {
    out->set_anchor_id(a.anchor_id);
    out->set_scene_id(a.scene_id);
    out->set_kind(static_cast<v1::AnchorKind>(a.kind));
    out->set_parent_object_id(a.parent_object_id);
    wire::to_proto(a.T_parent_anchor.T.translation(), a.T_parent_anchor.q, out->mutable_t_parent_anchor());
    out->set_radius_m(a.radius_m);
    out->set_active(a.active);
    out->set_retired(a.kind == v1::GRASP && stage == v1::POST_GRASP);
    out->set_author(a.author);
    out->set_created_unix_ms(a.created_unix_ms);
    out->set_updated_unix_ms(a.updated_unix_ms);
    // Reported at the stored poses, not whatever per-call override the ray scene last saw.
    pj::Isometry3d T_world_parent = pj::Isometry3d::Identity();
    if (!a.parent_object_id.empty()) {
      const int i = index(a.parent_object_id);
      if (i >= 0) T_world_parent = objects[static_cast<size_t>(i)].T_world_object.T;
    }
    wire::to_proto(pj::Vector3d(T_world_parent * a.T_parent_anchor.T.translation()), out->mutable_p_world());
  }

  void to_proto(v1::Scene* out) const {
    out->Clear();
    out->set_scene_id(scene_id);
    out->set_stage(stage);
    out->set_anchor_count(static_cast<uint32_t>(anchors.size()));
    for (const StoredObject& o : objects) {
      v1::SceneObject* so = out->add_objects();
      so->set_object_id(o.object_id);
      if (!o.asset.empty()) {
        so->set_asset(o.asset);
      } else {
        so->mutable_mesh()->set_format(o.mesh_format);  // bytes are not echoed back
      }
      so->set_scale(o.scale);
      wire::to_proto(o.T_world_object.T.translation(), o.T_world_object.q, so->mutable_t_world_object());
    }
  }

};

// ---------------------------------------------------------------------------------------------------

AnchorEngine::AnchorEngine(EngineOptions options)
    : options_(std::move(options)), store_(options_.db_path), incarnation_(new_incarnation()) {
  for (const StoredScene& stored : store_.load_scenes()) {
    auto state = std::make_shared<SceneState>();
    state->scene_id = stored.scene_id;
    state->journal = new_journal();
    state->stage = static_cast<v1::TaskStage>(stored.stage);
    for (const StoredObject& o : stored.objects) {
      std::shared_ptr<const pj::TriMesh> mesh;
      try {
        mesh = o.asset.empty() ? meshes_.from_bytes(store_.get_mesh(o.mesh_key), o.mesh_format, o.scale)
                               : meshes_.from_file(options_.assets_dir + "/meshes/" + o.asset + ".obj", o.scale);
      } catch (const std::exception& e) {
        throw StoreError("restoring scene " + wire::quoted(stored.scene_id) + " object " + wire::quoted(o.object_id) +
                         ": " + e.what());
      }
      state->rays.add_object(o.object_id, mesh, o.T_world_object.T);
      state->objects.push_back(o);
    }
    state->rays.commit();
    scenes_.emplace(stored.scene_id, state);
  }
  for (StoredAnchor& a : store_.load_anchors()) {
    auto it = scenes_.find(a.scene_id);
    if (it == scenes_.end()) continue;  // cannot happen with foreign keys on; be safe anyway
    scene_by_anchor_.emplace(a.anchor_id, a.scene_id);
    it->second->anchors.push_back(std::move(a));
  }
}

AnchorEngine::~AnchorEngine() { Shutdown(); }

AnchorEngine::LockedScene AnchorEngine::lock_scene(const std::string& scene_id) const {
  std::shared_ptr<SceneState> state;
  {
    std::shared_lock<std::shared_mutex> lock(scenes_mutex_);
    auto it = scenes_.find(scene_id);
    if (it == scenes_.end()) return {};
    state = it->second;
  }
  std::unique_lock<std::mutex> lock(state->mutex);
  if (state->deleted) return {};  // DeleteScene won the race for the scene's mutex
  return LockedScene{std::move(state), std::move(lock)};
}

AnchorEngine::LockedScene AnchorEngine::lock_scene_of_anchor(const std::string& anchor_id,
                                                             std::string* scene_id) const {
  {
    std::lock_guard<std::mutex> lock(anchor_index_mutex_);
    auto it = scene_by_anchor_.find(anchor_id);
    if (it == scene_by_anchor_.end()) return {};
    *scene_id = it->second;
  }
  return lock_scene(*scene_id);
}

Status AnchorEngine::load_object(const v1::SceneObject& object, const std::string& field, StoredObject* stored,
                                 std::shared_ptr<const pj::TriMesh>* mesh, std::string* upload) {
  if (std::string err = check_id(object.object_id(), field + ".object_id"); !err.empty()) return invalid(err);
  stored->object_id = object.object_id();
  const double scale = object.scale() == 0.0 ? 1.0 : object.scale();
  if (!(std::isfinite(scale) && scale >= kMinScale && scale <= kMaxScale)) {
    std::ostringstream msg;
    msg << field << ".scale: " << object.scale() << " must be in [" << kMinScale << ", " << kMaxScale << "]";
    return invalid(msg.str());
  }
  stored->scale = scale;
  if (object.has_t_world_object()) {
    pj::Isometry3d T_world_object;
    if (std::string err = wire::from_proto(object.t_world_object(), field + ".T_world_object", &T_world_object);
        !err.empty()) {
      return invalid(err);
    }
    stored->T_world_object = StoredPose(T_world_object);
  }
  try {
    switch (object.geometry_case()) {
      case v1::SceneObject::kAsset: {
        if (std::string err = check_id(object.asset(), field + ".asset"); !err.empty()) return invalid(err);
        const std::string path = options_.assets_dir + "/meshes/" + object.asset() + ".obj";
        if (!std::ifstream(path)) {
          return not_found(field + ".asset: no asset " + wire::quoted(object.asset()) + " (looked for " + path + ")");
        }
        stored->asset = object.asset();
        *mesh = meshes_.from_file(path, scale);
        return Status::OK;
      }
      case v1::SceneObject::kMesh: {
        const v1::MeshUpload& m = object.mesh();
        const std::string& format = m.format();
        if (std::find(std::begin(kMeshFormats), std::end(kMeshFormats), format) == std::end(kMeshFormats)) {
          return invalid(field + ".mesh.format: " + wire::quoted(format) +
                         " is not one of obj, stl, ply, gltf, glb, off");
        }
        if (m.data().empty()) return invalid(field + ".mesh.data: is empty");
        if (m.data().size() > meshes_.limits().max_bytes) {
          return invalid(field + ".mesh.data: " + std::to_string(m.data().size()) + " bytes is over the limit of " +
                         std::to_string(meshes_.limits().max_bytes));
        }
        *mesh = meshes_.from_bytes(m.data(), format, scale);
        stored->mesh_key = pj::content_hash(m.data()) + "-" + std::to_string(m.data().size()) + "." + format;
        stored->mesh_format = format;
        *upload = m.data();
        return Status::OK;
      }
      default:
        return invalid(field + ": set asset or mesh");
    }
  } catch (const pj::MeshError& e) {
    return invalid(field + (object.has_mesh() ? ".mesh" : ".asset") + ": " + e.what());
  }
}

Status AnchorEngine::CreateScene(const v1::CreateSceneRequest& req, v1::Scene* out) {
  if (std::string err = check_id(req.scene_id(), "scene_id"); !err.empty()) return invalid(err);
  if (static_cast<size_t>(req.objects_size()) > options_.max_objects_per_scene) {
    return invalid("objects: " + std::to_string(req.objects_size()) + " objects is over the limit of " +
                   std::to_string(options_.max_objects_per_scene));
  }
  auto state = std::make_shared<SceneState>();
  state->scene_id = req.scene_id();
  state->journal = new_journal();
  StoredScene stored{req.scene_id(), v1::PRE_GRASP, now_unix_ms(), {}};
  std::vector<std::pair<std::string, std::string>> uploads;
  for (int i = 0; i < req.objects_size(); ++i) {
    const std::string field = "objects[" + std::to_string(i) + "]";
    StoredObject o;
    o.scene_id = req.scene_id();
    std::shared_ptr<const pj::TriMesh> mesh;
    std::string upload;
    if (Status s = load_object(req.objects(i), field, &o, &mesh, &upload); !s.ok()) return s;
    if (state->index(o.object_id) >= 0) {
      return invalid(field + ".object_id: " + wire::quoted(o.object_id) + " is used twice");
    }
    state->rays.add_object(o.object_id, mesh, o.T_world_object.T);
    if (!upload.empty()) uploads.emplace_back(o.mesh_key, std::move(upload));
    state->objects.push_back(o);
  }
  state->rays.commit();
  stored.objects = state->objects;
  std::unique_lock<std::shared_mutex> lock(scenes_mutex_);
  if (scenes_.count(req.scene_id())) {
    return Status(StatusCode::ALREADY_EXISTS, "scene_id: scene " + wire::quoted(req.scene_id()) + " already exists");
  }
  try {
    for (const auto& [key, bytes] : uploads) store_.put_mesh(key, bytes);
    store_.insert_scene(stored);
  } catch (const StoreError& e) {
    return Status(StatusCode::INTERNAL, e.what());
  }
  scenes_.emplace(req.scene_id(), state);
  state->to_proto(out);
  return Status::OK;
}

Status AnchorEngine::GetScene(const v1::GetSceneRequest& req, v1::Scene* out) {
  LockedScene state = lock_scene(req.scene_id());
  if (!state) return not_found("scene_id: no scene " + wire::quoted(req.scene_id()));
  state->to_proto(out);
  return Status::OK;
}

Status AnchorEngine::ListScenes(const v1::ListScenesRequest&, v1::ListScenesResponse* out) {
  std::vector<std::shared_ptr<SceneState>> states;
  {
    std::shared_lock<std::shared_mutex> lock(scenes_mutex_);
    for (const auto& [id, s] : scenes_) states.push_back(s);
  }
  for (const auto& s : states) {
    std::lock_guard<std::mutex> lock(s->mutex);
    if (!s->deleted) s->to_proto(out->add_scenes());
  }
  return Status::OK;
}

Status AnchorEngine::DeleteScene(const v1::DeleteSceneRequest& req, v1::DeleteSceneResponse*) {
  std::unique_lock<std::shared_mutex> scenes_lock(scenes_mutex_);
  auto it = scenes_.find(req.scene_id());
  if (it == scenes_.end()) return not_found("scene_id: no scene " + wire::quoted(req.scene_id()));
  const std::shared_ptr<SceneState> state = it->second;
  // Wait for calls already inside the scene; later ones see `deleted` and answer NOT_FOUND.
  std::lock_guard<std::mutex> lock(state->mutex);
  try {
    store_.delete_scene(req.scene_id());  // its objects and anchors cascade
  } catch (const StoreError& e) {
    return Status(StatusCode::INTERNAL, e.what());
  }
  state->deleted = true;
  scenes_.erase(it);
  scenes_lock.unlock();
  // Published while the scene's mutex is held, before the journal closes: a watcher drains every
  // DELETED event and only then learns that the scene is gone.
  for (const StoredAnchor& a : state->anchors) {
    {
      std::lock_guard<std::mutex> index_lock(anchor_index_mutex_);
      scene_by_anchor_.erase(a.anchor_id);
    }
    v1::AnchorEvent event;
    event.set_type(v1::AnchorEvent::DELETED);
    event.mutable_anchor()->set_anchor_id(a.anchor_id);
    event.mutable_anchor()->set_scene_id(req.scene_id());
    event.set_stage(state->stage);
    state->journal->append(std::move(event));
  }
  state->journal->close_deleted();
  return Status::OK;
}

Status AnchorEngine::AddObject(const v1::AddObjectRequest& req, v1::Scene* out) {
  LockedScene state = lock_scene(req.scene_id());
  if (!state) return not_found("scene_id: no scene " + wire::quoted(req.scene_id()));
  if (state->objects.size() >= options_.max_objects_per_scene) {
    return Status(StatusCode::RESOURCE_EXHAUSTED, "object: scene " + wire::quoted(req.scene_id()) +
                                                      " already holds the maximum of " +
                                                      std::to_string(options_.max_objects_per_scene) + " objects");
  }
  StoredObject o;
  o.scene_id = req.scene_id();
  std::shared_ptr<const pj::TriMesh> mesh;
  std::string upload;
  if (Status s = load_object(req.object(), "object", &o, &mesh, &upload); !s.ok()) return s;
  if (state->index(o.object_id) >= 0) {
    return Status(StatusCode::ALREADY_EXISTS, "object.object_id: " + wire::quoted(o.object_id) +
                                                  " is already in scene " + wire::quoted(req.scene_id()));
  }
  try {
    if (!upload.empty()) store_.put_mesh(o.mesh_key, upload);
    store_.insert_object(o);
  } catch (const StoreError& e) {
    return Status(StatusCode::INTERNAL, e.what());
  }
  state->rays.add_object(o.object_id, mesh, o.T_world_object.T);
  state->rays.commit();
  state->objects.push_back(o);
  state->to_proto(out);
  return Status::OK;
}

Status AnchorEngine::SetObjectPoses(const v1::SetObjectPosesRequest& req, v1::Scene* out) {
  LockedScene state = lock_scene(req.scene_id());
  if (!state) return not_found("scene_id: no scene " + wire::quoted(req.scene_id()));
  std::vector<StoredObject> changed;
  for (int k = 0; k < req.object_poses_size(); ++k) {
    const std::string field = "object_poses[" + std::to_string(k) + "]";
    const int i = state->index(req.object_poses(k).object_id());
    if (i < 0) return not_found(field + ".object_id: no object " + wire::quoted(req.object_poses(k).object_id()));
    StoredObject o = state->objects[static_cast<size_t>(i)];
    pj::Isometry3d T_world_object;
    if (std::string err =
            wire::from_proto(req.object_poses(k).t_world_object(), field + ".T_world_object", &T_world_object);
        !err.empty()) {
      return invalid(err);
    }
    o.T_world_object = StoredPose(T_world_object);
    changed.push_back(o);
  }
  try {
    store_.update_object_poses(changed);
  } catch (const StoreError& e) {
    return Status(StatusCode::INTERNAL, e.what());
  }
  for (const StoredObject& o : changed) state->objects[static_cast<size_t>(state->index(o.object_id))] = o;
  state->to_proto(out);
  return Status::OK;
}

Status AnchorEngine::SetStage(const v1::SetStageRequest& req, v1::Scene* out) {
  LockedScene state = lock_scene(req.scene_id());
  if (!state) return not_found("scene_id: no scene " + wire::quoted(req.scene_id()));
  if (!v1::TaskStage_IsValid(req.stage())) {
    return invalid("stage: " + std::to_string(req.stage()) + " is not a TaskStage");
  }
  const v1::TaskStage stage = stage_or_default(req.stage());
  try {
    store_.set_stage(req.scene_id(), stage);
  } catch (const StoreError& e) {
    return Status(StatusCode::INTERNAL, e.what());
  }
  const bool changed = state->stage != stage;
  state->stage = stage;
  if (changed) {
    v1::AnchorEvent event;
    event.set_type(v1::AnchorEvent::STAGE_CHANGED);
    event.set_stage(stage);
    state->journal->append(std::move(event));
  }
  state->to_proto(out);
  return Status::OK;
}

// ---------------------------------------------------------------------------------------------------

Status AnchorEngine::CreateAnchor(const v1::CreateAnchorRequest& req, v1::Anchor* out) {
  LockedScene state = lock_scene(req.scene_id());
  if (!state) return not_found("scene_id: no scene " + wire::quoted(req.scene_id()));
  if (req.kind() != v1::GRASP && req.kind() != v1::PLACE) {
    return invalid("kind: " + wire::enum_text(v1::AnchorKind_Name(req.kind()), req.kind()) + " is not GRASP or PLACE");
  }
  const double radius = req.radius_m() == 0.0 ? options_.default_radius_m : req.radius_m();
  if (!(std::isfinite(radius) && radius > 0.0 && radius <= options_.max_radius_m)) {
    std::ostringstream msg;
    msg << "radius_m: " << req.radius_m() << " must be in (0, " << options_.max_radius_m << "] metres";
    return invalid(msg.str());
  }
  if (req.author().size() > kMaxAuthorLength) return invalid("author: longer than 256 characters");

  if (!req.anchor_id().empty()) {
    if (std::string err = check_id(req.anchor_id(), "anchor_id"); !err.empty()) return invalid(err);
  }
  StoredAnchor a;
  a.scene_id = req.scene_id();
  a.kind = req.kind();
  a.radius_m = radius;
  a.author = req.author();

  // Ray and pixel placement: cast into the scene, attach to what was hit.
  auto place_by_ray = [&](const pj::Vector3d& origin, const pj::Vector3d& dir, bool attach_to_world,
                          const std::string& field) -> Status {
    if (Status s = state->apply_poses(req.object_poses()); !s.ok()) return s;
    const pj::RayHit hit = state->rays.cast(origin, dir);  // unit already
    if (!hit.hit) return not_found(field + ": the ray hits nothing in scene " + wire::quoted(req.scene_id()));
    const pj::Isometry3d T_world_anchor = pj::frame_from_normal(hit.p_world, hit.n_world);
    if (attach_to_world) {
      a.T_parent_anchor = StoredPose(T_world_anchor);
    } else {
      a.parent_object_id = state->rays.object_id(hit.object_index);
      a.T_parent_anchor = StoredPose(state->rays.pose(hit.object_index).inverse() * T_world_anchor);
    }
    return Status::OK;
  };

  switch (req.placement_case()) {
    case v1::CreateAnchorRequest::kExplicitPose: {
      const v1::ExplicitPlacement& p = req.explicit_pose();
      if (!p.parent_object_id().empty() && state->index(p.parent_object_id()) < 0) {
        return not_found("explicit_pose.parent_object_id: no object " + wire::quoted(p.parent_object_id()) +
                         " in scene " + wire::quoted(req.scene_id()));
      }
      if (!p.has_t_parent_anchor()) return invalid("explicit_pose.T_parent_anchor: missing");
      pj::Isometry3d T_parent_anchor;
      if (std::string err = wire::from_proto(p.t_parent_anchor(), "explicit_pose.T_parent_anchor", &T_parent_anchor);
          !err.empty()) {
        return invalid(err);
      }
      a.T_parent_anchor = StoredPose(T_parent_anchor);
      a.parent_object_id = p.parent_object_id();
      break;
    }
    case v1::CreateAnchorRequest::kRay: {
      pj::Vector3d origin, dir;
      if (std::string err = wire::from_proto(req.ray().origin_world(), "ray.origin_world", false, &origin);
          !err.empty()) {
        return invalid(err);
      }
      if (std::string err = wire::direction_from_proto(req.ray().direction_world(), "ray.direction_world", &dir);
          !err.empty()) {
        return invalid(err);
      }
      if (Status s = place_by_ray(origin, dir, req.ray().attach_to_world(), "ray"); !s.ok()) return s;
      break;
    }
    case v1::CreateAnchorRequest::kPixel: {
      const v1::PixelPlacement& p = req.pixel();
      pj::Camera camera;
      if (std::string err = wire::from_proto(p.camera(), "pixel.camera", &camera); !err.empty()) return invalid(err);
      if (Status s = check_image_size(p.camera().intrinsics(), "pixel.camera.intrinsics"); !s.ok()) return s;
      const int W = camera.intrinsics.width, H = camera.intrinsics.height;
      if (!(std::isfinite(p.u()) && std::isfinite(p.v()) && p.u() >= -0.5 && p.u() <= W - 0.5 && p.v() >= -0.5 &&
            p.v() <= H - 0.5)) {
        std::ostringstream msg;
        msg << "pixel: (u, v) = (" << p.u() << ", " << p.v() << ") lies outside the " << W << "x" << H << " image";
        return invalid(msg.str());
      }
      const pj::Vector3d dir = camera.ray_world(pj::Vector2d(p.u(), p.v()));
      if (Status s = place_by_ray(camera.T_world_cam.translation(), dir, p.attach_to_world(), "pixel"); !s.ok()) {
        return s;
      }
      break;
    }
    default:
      return invalid("placement: set one of explicit_pose, ray or pixel");
  }

  if (!req.anchor_id().empty()) {
    // A client-chosen id makes the create safe to retry: the same request answers with the anchor
    // it created (no second event); a different one under the same id is refused.
    std::string owner;
    {
      std::lock_guard<std::mutex> index_lock(anchor_index_mutex_);
      auto it = scene_by_anchor_.find(req.anchor_id());
      if (it != scene_by_anchor_.end()) owner = it->second;
    }
    if (!owner.empty() && owner != req.scene_id()) {
      return Status(StatusCode::ALREADY_EXISTS, "anchor_id: " + wire::quoted(req.anchor_id()) + " is taken in scene " +
                                                    wire::quoted(owner));
    }
    if (const StoredAnchor* existing = state->find_anchor(req.anchor_id())) {
      const bool same = existing->kind == a.kind && existing->radius_m == a.radius_m && existing->author == a.author &&
                        existing->parent_object_id == a.parent_object_id &&
                        existing->T_parent_anchor.T.isApprox(a.T_parent_anchor.T, 1e-12);
      if (!same) {
        return Status(StatusCode::ALREADY_EXISTS, "anchor_id: " + wire::quoted(req.anchor_id()) +
                                                      " already exists with another kind, radius, author or pose");
      }
      state->to_proto(*existing, out);
      return Status::OK;
    }
    a.anchor_id = req.anchor_id();
  } else {
    a.anchor_id = new_anchor_id();
  }
  if (state->anchors.size() >= options_.max_anchors_per_scene) {
    return Status(StatusCode::RESOURCE_EXHAUSTED, "scene " + wire::quoted(req.scene_id()) +
                                                      " already holds the maximum of " +
                                                      std::to_string(options_.max_anchors_per_scene) + " anchors");
  }
  a.created_unix_ms = a.updated_unix_ms = now_unix_ms();
  try {
    store_.upsert_anchor(a);
  } catch (const StoreError& e) {
    return Status(StatusCode::INTERNAL, e.what());
  }
  {
    std::lock_guard<std::mutex> index_lock(anchor_index_mutex_);
    scene_by_anchor_.emplace(a.anchor_id, a.scene_id);
  }
  state->anchors.push_back(a);
  state->to_proto(a, out);
  v1::AnchorEvent event;
  event.set_type(v1::AnchorEvent::CREATED);
  *event.mutable_anchor() = *out;
  event.set_stage(state->stage);
  state->journal->append(std::move(event));
  return Status::OK;
}

Status AnchorEngine::GetAnchor(const v1::GetAnchorRequest& req, v1::Anchor* out) {
  std::string scene_id;
  LockedScene state = lock_scene_of_anchor(req.anchor_id(), &scene_id);
  if (!state) return not_found("anchor_id: no anchor " + wire::quoted(req.anchor_id()));
  const StoredAnchor* a = state->find_anchor(req.anchor_id());
  if (a == nullptr) return not_found("anchor_id: no anchor " + wire::quoted(req.anchor_id()));
  state->to_proto(*a, out);
  return Status::OK;
}

Status AnchorEngine::ListAnchors(const v1::ListAnchorsRequest& req, v1::ListAnchorsResponse* out) {
  LockedScene state = lock_scene(req.scene_id());
  if (!state) return not_found("scene_id: no scene " + wire::quoted(req.scene_id()));
  if (!v1::AnchorKind_IsValid(req.kind())) {
    return invalid("kind: " + std::to_string(req.kind()) + " is not an AnchorKind");
  }
  for (const StoredAnchor& a : state->anchors) {
    if (req.kind() != v1::ANCHOR_KIND_UNSPECIFIED && a.kind != req.kind()) continue;
    if (req.drawn_only() && !state->drawn(a)) continue;
    state->to_proto(a, out->add_anchors());
  }
  return Status::OK;
}

Status AnchorEngine::UpdateAnchor(const v1::UpdateAnchorRequest& req, v1::Anchor* out) {
  std::string scene_id;
  LockedScene state = lock_scene_of_anchor(req.anchor_id(), &scene_id);
  if (!state) return not_found("anchor_id: no anchor " + wire::quoted(req.anchor_id()));
  StoredAnchor* current = state->find_anchor(req.anchor_id());
  if (current == nullptr) return not_found("anchor_id: no anchor " + wire::quoted(req.anchor_id()));
  StoredAnchor a = *current;
  if (req.has_radius_m()) {
    if (!(std::isfinite(req.radius_m()) && req.radius_m() > 0.0 && req.radius_m() <= options_.max_radius_m)) {
      std::ostringstream msg;
      msg << "radius_m: " << req.radius_m() << " must be in (0, " << options_.max_radius_m << "] metres";
      return invalid(msg.str());
    }
    a.radius_m = req.radius_m();
  }
  if (req.has_active()) a.active = req.active();
  // Stored poses: re-parenting keeps the anchor where it is in the world unless a pose is given.
  auto T_world_stored = [&](const std::string& object_id) {
    if (object_id.empty()) return pj::Isometry3d::Identity();
    return state->objects[static_cast<size_t>(state->index(object_id))].T_world_object.T;
  };
  if (req.has_parent_object_id()) {
    if (!req.parent_object_id().empty() && state->index(req.parent_object_id()) < 0) {
      return not_found("parent_object_id: no object " + wire::quoted(req.parent_object_id()) + " in scene " +
                       wire::quoted(scene_id));
    }
    const pj::Isometry3d T_world_anchor = T_world_stored(a.parent_object_id) * a.T_parent_anchor.T;
    a.parent_object_id = req.parent_object_id();
    a.T_parent_anchor = StoredPose(T_world_stored(a.parent_object_id).inverse() * T_world_anchor);
  }
  if (req.has_t_parent_anchor()) {
    pj::Isometry3d T_parent_anchor;
    if (std::string err = wire::from_proto(req.t_parent_anchor(), "T_parent_anchor", &T_parent_anchor); !err.empty()) {
      return invalid(err);
    }
    a.T_parent_anchor = StoredPose(T_parent_anchor);
  }
  a.updated_unix_ms = std::max(now_unix_ms(), a.created_unix_ms);
  try {
    store_.upsert_anchor(a);
  } catch (const StoreError& e) {
    return Status(StatusCode::INTERNAL, e.what());
  }
  *current = a;
  state->fixed.erase_prefix(a.anchor_id + "@");  // a moved anchor's captured mask is stale
  state->to_proto(a, out);
  v1::AnchorEvent event;
  event.set_type(v1::AnchorEvent::UPDATED);
  *event.mutable_anchor() = *out;
  event.set_stage(state->stage);
  state->journal->append(std::move(event));
  return Status::OK;
}

Status AnchorEngine::DeleteAnchor(const v1::DeleteAnchorRequest& req, v1::DeleteAnchorResponse*) {
  std::string scene_id;
  LockedScene state = lock_scene_of_anchor(req.anchor_id(), &scene_id);
  if (!state) return not_found("anchor_id: no anchor " + wire::quoted(req.anchor_id()));
  if (state->find_anchor(req.anchor_id()) == nullptr) {
    return not_found("anchor_id: no anchor " + wire::quoted(req.anchor_id()));
  }
  try {
    store_.delete_anchor(req.anchor_id());
  } catch (const StoreError& e) {
    return Status(StatusCode::INTERNAL, e.what());
  }
  state->anchors.erase(std::find_if(state->anchors.begin(), state->anchors.end(),
                                    [&](const StoredAnchor& a) { return a.anchor_id == req.anchor_id(); }));
  state->fixed.erase_prefix(req.anchor_id() + "@");
  {
    std::lock_guard<std::mutex> index_lock(anchor_index_mutex_);
    scene_by_anchor_.erase(req.anchor_id());
  }
  v1::AnchorEvent event;
  event.set_type(v1::AnchorEvent::DELETED);
  event.mutable_anchor()->set_anchor_id(req.anchor_id());
  event.mutable_anchor()->set_scene_id(scene_id);
  event.set_stage(state->stage);
  state->journal->append(std::move(event));
  return Status::OK;
}

// ---------------------------------------------------------------------------------------------------

Status AnchorEngine::Raycast(const v1::RaycastRequest& req, v1::RaycastResponse* out) {
  LockedScene state = lock_scene(req.scene_id());
  if (!state) return not_found("scene_id: no scene " + wire::quoted(req.scene_id()));
  pj::Vector3d origin, dir;
  if (std::string err = wire::from_proto(req.origin_world(), "origin_world", false, &origin); !err.empty()) {
    return invalid(err);
  }
  if (std::string err = wire::direction_from_proto(req.direction_world(), "direction_world", &dir); !err.empty()) {
    return invalid(err);
  }
  if (!(std::isfinite(req.max_distance_m()) && req.max_distance_m() >= 0.0)) {
    return invalid("max_distance_m: " + std::to_string(req.max_distance_m()) + " must be finite and >= 0");
  }
  const double t_far = req.max_distance_m() == 0.0 ? std::numeric_limits<double>::infinity() : req.max_distance_m();
  if (Status s = state->apply_poses(req.object_poses()); !s.ok()) return s;
  const pj::RayHit hit = state->rays.cast(origin, dir, 0.0, t_far);
  out->set_hit(hit.hit);
  if (!hit.hit) return Status::OK;
  out->set_object_id(state->rays.object_id(hit.object_index));
  wire::to_proto(hit.p_world, out->mutable_p_world());
  wire::to_proto(hit.n_world, out->mutable_n_world());
  wire::to_proto(hit.p_object, out->mutable_p_object());
  out->set_distance_m(hit.distance);
  return Status::OK;
}

namespace {

// Decodes the optional base frame into `frame` (RGB8), checking its size against the camera.
Status decode_frame(const v1::Image& image, int width, int height, cv::Mat3b* frame) {
  if (image.encoding() == v1::Image::RAW_RGB8) {
    if (image.width() != static_cast<uint32_t>(width) || image.height() != static_cast<uint32_t>(height)) {
      return invalid("rgb: " + std::to_string(image.width()) + "x" + std::to_string(image.height()) +
                     " does not match camera.intrinsics " + std::to_string(width) + "x" + std::to_string(height));
    }
    const size_t expected = static_cast<size_t>(width) * height * 3;
    if (image.data().size() != expected) {
      return invalid("rgb.data: " + std::to_string(image.data().size()) + " bytes, expected " +
                     std::to_string(expected) + " for RAW_RGB8 " + std::to_string(width) + "x" +
                     std::to_string(height));
    }
    frame->create(height, width);
    std::memcpy(frame->data, image.data().data(), expected);
    return Status::OK;
  }
  if (image.encoding() == v1::Image::PNG) {
    try {
      // The size comes from the PNG header: a frame of the wrong size is refused before decoding.
      const cv::Size size = pj::png_size(image.data());
      if (size.width != width || size.height != height) {
        return invalid("rgb: PNG is " + std::to_string(size.width) + "x" + std::to_string(size.height) +
                       ", camera.intrinsics say " + std::to_string(width) + "x" + std::to_string(height));
      }
      *frame = pj::decode_png_rgb(image.data());
    } catch (const std::exception& e) {
      return invalid(std::string("rgb.data: ") + e.what());
    }
    if (frame->cols != width || frame->rows != height) {
      return invalid("rgb.data: PNG decoded to " + std::to_string(frame->cols) + "x" + std::to_string(frame->rows) +
                     ", its header says " + std::to_string(width) + "x" + std::to_string(height));
    }
    return Status::OK;
  }
  return invalid("rgb.encoding: " + wire::enum_text(v1::Image::Encoding_Name(image.encoding()), image.encoding()) +
                 " is not RAW_RGB8 or PNG");
}

// Copies the optional observed depth into `depth_m` (camera size, RAW_DEPTH32F), rejecting what
// would make occlusion meaningless: the wrong size or encoding, NaN, negative or -inf values. 0
// (unknown) and +inf (nothing seen) are kept: they hide nothing.
Status decode_depth(const v1::Image& image, int width, int height, std::vector<float>* depth_m) {
  static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "RAW_DEPTH32F is little-endian float32");
  if (image.encoding() != v1::Image::RAW_DEPTH32F) {
    return invalid("depth.encoding: " + v1::Image::Encoding_Name(image.encoding()) + " (" +
                   std::to_string(image.encoding()) + ") is not RAW_DEPTH32F");
  }
  if (image.width() != static_cast<uint32_t>(width) || image.height() != static_cast<uint32_t>(height)) {
    return invalid("depth: " + std::to_string(image.width()) + "x" + std::to_string(image.height()) +
                   " does not match camera.intrinsics " + std::to_string(width) + "x" + std::to_string(height));
  }
  const size_t n = static_cast<size_t>(width) * height;
  if (image.data().size() != n * sizeof(float)) {
    return invalid("depth.data: " + std::to_string(image.data().size()) + " bytes, expected " +
                   std::to_string(n * sizeof(float)) + " for RAW_DEPTH32F " + std::to_string(width) + "x" +
                   std::to_string(height));
  }
  depth_m->resize(n);
  std::memcpy(depth_m->data(), image.data().data(), n * sizeof(float));
  for (size_t i = 0; i < n; ++i) {
    const float d = (*depth_m)[i];
    if (d >= 0.0f) continue;  // false for NaN and negatives
    std::ostringstream msg;
    msg << "depth.data: pixel (" << i % static_cast<size_t>(width) << ", " << i / static_cast<size_t>(width) << ") is "
        << d << (std::isnan(d) ? "" : " m") << "; depth must be >= 0 metres (0 = unknown, +inf = nothing seen)";
    return invalid(msg.str());
  }
  return Status::OK;
}

}  // namespace

Status AnchorEngine::check_image_size(const v1::Intrinsics& k, const std::string& field) const {
  // Checked on the wire's uint32 values: a size that int cannot hold is reported as sent.
  const uint64_t pixels = static_cast<uint64_t>(k.width()) * k.height();
  if (pixels > options_.max_image_pixels) {
    return invalid(field + ": " + std::to_string(k.width()) + "x" + std::to_string(k.height()) + " is " +
                   std::to_string(pixels) + " pixels, over the limit of " + std::to_string(options_.max_image_pixels) +
                   " per image");
  }
  return Status::OK;
}

Status AnchorEngine::RenderMasks(const v1::RenderMasksRequest& req, v1::RenderMasksResponse* out,
                                 const std::function<bool()>& cancelled) {
  LockedScene state = lock_scene(req.scene_id());
  if (!state) return not_found("scene_id: no scene " + wire::quoted(req.scene_id()));
  pj::Camera camera;
  if (std::string err = wire::from_proto(req.camera(), "camera", &camera); !err.empty()) return invalid(err);
  if (Status s = check_image_size(req.camera().intrinsics(), "camera.intrinsics"); !s.ok()) return s;
  if (!v1::MaskMode_IsValid(req.mode())) return invalid("mode: " + std::to_string(req.mode()) + " is not a MaskMode");
  if (!v1::MaskEncoding_IsValid(req.mask_encoding())) {
    return invalid("mask_encoding: " + std::to_string(req.mask_encoding()) + " is not a MaskEncoding");
  }
  const double alpha = req.overlay().alpha() == 0.0 ? 0.5 : req.overlay().alpha();
  if (!(std::isfinite(alpha) && alpha > 0.0 && alpha <= 1.0)) {
    return invalid("overlay.alpha: " + std::to_string(req.overlay().alpha()) + " must be in (0, 1]");
  }
  if (!v1::HiddenPolicy_IsValid(req.hidden())) {
    return invalid("hidden: " + std::to_string(req.hidden()) + " is not a HiddenPolicy (GHOST, HIDE or SOLID)");
  }
  const double depth_tolerance_m =
      req.depth_tolerance_m() == 0.0 ? pj::kDefaultDepthTolerance_m : req.depth_tolerance_m();
  if (!(std::isfinite(depth_tolerance_m) && depth_tolerance_m > 0.0 && depth_tolerance_m <= 1.0)) {
    return invalid("depth_tolerance_m: " + std::to_string(req.depth_tolerance_m()) + " must be in [0, 1] metres");
  }
  pj::OverlayStyle style;
  style.hidden = req.hidden() == v1::HIDE ? pj::HiddenPolicy::kHide
                 : req.hidden() == v1::SOLID ? pj::HiddenPolicy::kSolid
                                             : pj::HiddenPolicy::kGhost;
  for (const auto& [has, hex, name, rgb] :
       {std::tuple{req.overlay().has_grasp_rgb(), req.overlay().grasp_rgb(), "grasp_rgb", &style.grasp_rgb},
        std::tuple{req.overlay().has_place_rgb(), req.overlay().place_rgb(), "place_rgb", &style.place_rgb}}) {
    if (!has) continue;
    if (hex > 0xFFFFFFu) {
      return invalid(std::string("overlay.") + name + ": " + std::to_string(hex) + " is not 0xRRGGBB");
    }
    *rgb = cv::Vec3b(static_cast<uint8_t>(hex >> 16), static_cast<uint8_t>(hex >> 8), static_cast<uint8_t>(hex));
  }
  const bool want_frame = req.has_rgb();
  const v1::Image::Encoding frame_encoding =
      req.overlay_encoding() == v1::Image::ENCODING_UNSPECIFIED ? req.rgb().encoding() : req.overlay_encoding();
  // An unset overlay_encoding follows rgb.encoding, which decode_frame checks (and names) itself.
  if (want_frame && req.overlay_encoding() != v1::Image::ENCODING_UNSPECIFIED &&
      frame_encoding != v1::Image::RAW_RGB8 && frame_encoding != v1::Image::PNG) {
    return invalid("overlay_encoding: " + wire::enum_text(v1::Image::Encoding_Name(frame_encoding), frame_encoding) +
                   " is not RAW_RGB8 or PNG");
  }
  const int W = camera.intrinsics.width, H = camera.intrinsics.height;
  // Buffers sized for an unusually large frame are freed when the call ends, however it ends.
  struct ReleaseLargeBuffers {
    SceneState* state;
    bool large;
    ~ReleaseLargeBuffers() {
      if (!large) return;
      state->renderer.release();
      state->mask = pj::AnchorMask{};
      state->frame.release();
      std::vector<uint32_t>().swap(state->runs);
      std::vector<float>().swap(state->depth_m);
    }
  } release{state.state.get(), static_cast<uint64_t>(W) * static_cast<uint64_t>(H) > options_.keep_buffers_pixels};

  if (want_frame) {
    if (Status s = decode_frame(req.rgb(), W, H, &state->frame); !s.ok()) return s;
  }
  pj::DepthView depth_view;
  if (req.has_depth()) {
    if (Status s = decode_depth(req.depth(), W, H, &state->depth_m); !s.ok()) return s;
    depth_view = pj::DepthView{state->depth_m.data(), W, H, depth_tolerance_m};
  }
  const pj::DepthView* depth = req.has_depth() ? &depth_view : nullptr;
  if (Status s = state->apply_poses(req.object_poses()); !s.ok()) return s;
  if (req.recapture_fixed()) state->fixed.clear();

  // Bounded work: the pixels DECAL would trace, summed over the drawn anchors, before tracing any.
  const pj::Isometry3d T_cam_world = camera.T_world_cam.inverse();
  uint64_t traced_pixels = 0;
  for (const StoredAnchor& a : state->anchors) {
    if (!state->drawn(a)) continue;
    const pj::Vector3d c_cam = T_cam_world * (state->T_world_parent(a) * a.T_parent_anchor.T.translation());
    traced_pixels += static_cast<uint64_t>(pj::projected_sphere_roi(camera, c_cam, a.radius_m).area());
  }
  if (traced_pixels > options_.max_traced_pixels) {
    return Status(StatusCode::RESOURCE_EXHAUSTED,
                  "camera: the drawn anchors cover " + std::to_string(traced_pixels) +
                      " pixels to trace, over the limit of " + std::to_string(options_.max_traced_pixels) +
                      " per RenderMasks call (fewer or smaller anchors, or a smaller image)");
  }
  const Status kCancelled(StatusCode::CANCELLED, "the client cancelled or its deadline passed");

  const std::string size_key = "@" + std::to_string(W) + "x" + std::to_string(H);
  for (const StoredAnchor& stored : state->anchors) {
    if (!state->drawn(stored)) continue;
    if (cancelled && cancelled()) return kCancelled;
    const StoredAnchor* a = &stored;
    const pj::MaskAnchor anchor{state->T_world_parent(*a) * a->T_parent_anchor.T.translation(), a->radius_m};
    const pj::AnchorMask* mask = &state->mask;
    if (req.mode() == v1::FIXED) {
      // The paper's baseline: captured at the first call of an episode, then frozen.
      const std::string key = a->anchor_id + size_key;
      mask = state->fixed.find(key);
      if (mask == nullptr) {
        if (!state->renderer.render(state->rays, camera, anchor, pj::MaskMode::kDecal, &state->mask, depth,
                                    cancelled)) {
          return kCancelled;
        }
        state->fixed.store(key, state->mask);
        mask = state->fixed.find(key);
      }
    } else {
      const pj::MaskMode mode = req.mode() == v1::DISK ? pj::MaskMode::kDisk : pj::MaskMode::kDecal;
      if (!state->renderer.render(state->rays, camera, anchor, mode, &state->mask, depth, cancelled)) return kCancelled;
    }

    v1::AnchorMask* m = out->add_masks();
    m->set_anchor_id(a->anchor_id);
    m->set_kind(static_cast<v1::AnchorKind>(a->kind));
    m->mutable_bbox()->set_x(static_cast<uint32_t>(mask->bbox.x));
    m->mutable_bbox()->set_y(static_cast<uint32_t>(mask->bbox.y));
    m->mutable_bbox()->set_width(static_cast<uint32_t>(mask->bbox.width));
    m->mutable_bbox()->set_height(static_cast<uint32_t>(mask->bbox.height));
    m->set_centre_u(mask->centre_px.x());
    m->set_centre_v(mask->centre_px.y());
    m->set_centre_in_front(mask->centre_in_front);
    m->set_occluded(mask->occluded);
    m->set_visible_fraction(mask->visible_fraction);
    m->set_pixel_count(static_cast<uint32_t>(mask->pixel_count));
    m->mutable_hidden_bbox()->set_x(static_cast<uint32_t>(mask->hidden_bbox.x));
    m->mutable_hidden_bbox()->set_y(static_cast<uint32_t>(mask->hidden_bbox.y));
    m->mutable_hidden_bbox()->set_width(static_cast<uint32_t>(mask->hidden_bbox.width));
    m->mutable_hidden_bbox()->set_height(static_cast<uint32_t>(mask->hidden_bbox.height));
    m->set_hidden_pixel_count(static_cast<uint32_t>(mask->hidden_pixel_count));
    // The visible and the hidden pixels, each over its own tight box.
    for (const auto& [label, count, box, runs, png] :
         {std::tuple{pj::kMaskVisible, mask->pixel_count, mask->bbox, m->mutable_rle_runs(), m->mutable_png()},
          std::tuple{pj::kMaskHidden, mask->hidden_pixel_count, mask->hidden_bbox, m->mutable_hidden_rle_runs(),
                     m->mutable_hidden_png()}}) {
      if (count == 0) continue;
      if (req.mask_encoding() == v1::PNG) {
        const cv::Rect local(box.x - mask->roi.x, box.y - mask->roi.y, box.width, box.height);
        cv::Mat1b part;
        cv::compare(mask->roi_mask(local), label, part, cv::CMP_EQ);  // 255 where labelled
        *png = pj::encode_png_gray(part);
      } else {
        pj::rle_encode(*mask, &state->runs, label);
        runs->Add(state->runs.begin(), state->runs.end());
      }
    }
    if (want_frame) {
      pj::composite(*mask, a->kind == v1::GRASP ? style.grasp_rgb : style.place_rgb, alpha, style.hidden,
                    &state->frame);
    }
  }
  out->set_stage(state->stage);
  if (want_frame) {
    v1::Image* img = out->mutable_composited();
    img->set_width(static_cast<uint32_t>(W));
    img->set_height(static_cast<uint32_t>(H));
    img->set_encoding(frame_encoding);
    if (frame_encoding == v1::Image::PNG) {
      img->set_data(pj::encode_png_rgb(state->frame));
    } else {
      img->set_data(reinterpret_cast<const char*>(state->frame.data), static_cast<size_t>(W) * H * 3);
    }
  }
  return Status::OK;
}

// ---------------------------------------------------------------------------------------------------

std::shared_ptr<EventJournal> AnchorEngine::new_journal() {
  const uint64_t n = ++journals_created_;
  auto journal = std::make_shared<EventJournal>(incarnation_ + "-" + std::to_string(n), options_.watch_history_events);
  if (shutdown_) journal->close_shutdown();
  return journal;
}

Status AnchorEngine::OpenWatch(const v1::WatchAnchorsRequest& req, std::vector<v1::AnchorEvent>* first_events,
                               std::shared_ptr<const EventJournal>* journal, uint64_t* sequence) {
  if (shutdown_) return Status(StatusCode::UNAVAILABLE, "the anchor server is shutting down");
  LockedScene state = lock_scene(req.scene_id());
  if (!state) return not_found("scene_id: no scene " + wire::quoted(req.scene_id()));
  *journal = state->journal;
  const bool resume_asked = !req.stream_id().empty() || req.resume_after_sequence() != 0;
  if (resume_asked && req.stream_id() == state->journal->stream_id() &&
      state->journal->can_resume_after(req.resume_after_sequence())) {
    *sequence = req.resume_after_sequence();
    return Status::OK;
  }
  // Every append for this scene happens under its mutex, which we hold: the snapshot is exact.
  *sequence = state->journal->last_sequence();
  auto marker = [&](v1::AnchorEvent::Type type) {
    v1::AnchorEvent e;
    e.set_type(type);
    e.set_stage(state->stage);
    e.set_sequence(*sequence);
    e.set_stream_id(state->journal->stream_id());
    return e;
  };
  if (resume_asked) first_events->push_back(marker(v1::AnchorEvent::RESYNC));
  for (const StoredAnchor& a : state->anchors) {
    v1::AnchorEvent e = marker(v1::AnchorEvent::SNAPSHOT);
    state->to_proto(a, e.mutable_anchor());
    first_events->push_back(std::move(e));
  }
  first_events->push_back(marker(v1::AnchorEvent::SYNCED));
  return Status::OK;
}

void AnchorEngine::Shutdown() {
  shutdown_ = true;
  std::shared_lock<std::shared_mutex> lock(scenes_mutex_);
  for (const auto& [id, state] : scenes_) state->journal->close_shutdown();
}

bool AnchorEngine::shutting_down() const { return shutdown_; }

}  // namespace spacevla::anchor_server
