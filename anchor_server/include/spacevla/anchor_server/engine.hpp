// AnchorEngine: the anchor server's logic as an in-process library. The gRPC service
// (service.hpp) is a thin adapter over it; the episode runner may call it directly.
//
// Inputs and outputs are the spacevla.v1 messages; every method validates its request at this
// boundary and returns INVALID_ARGUMENT / NOT_FOUND / ALREADY_EXISTS with a message that names the
// offending field. Writes reach SQLite (store.hpp) before a method returns OK.
//
// Thread safety: all methods may be called concurrently. Each scene has its own mutex, so masks for
// different scenes render in parallel.
#pragma once

#include <grpcpp/support/status.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "spacevla/anchor_server/event_journal.hpp"
#include "spacevla/anchor_server/store.hpp"
#include "spacevla/projection/mesh.hpp"
#include "spacevla/v1/anchor.pb.h"

namespace spacevla::anchor_server {

struct EngineOptions {
  std::string db_path = "anchors.db";  // SQLite file; ":memory:" for a throwaway server
  std::string assets_dir;              // holds meshes/<asset>.obj
  double default_radius_m = 0.02;
  double max_radius_m = 1.0;           // radii above this are rejected as absurd
  size_t max_objects_per_scene = 256;
  size_t max_anchors_per_scene = 1024;
  size_t watch_history_events = 4096;  // per scene; a watcher further behind gets RESYNC + a snapshot
  // Bounded work per request (each check happens before the work it bounds).
  uint64_t max_image_pixels = 4u << 20;          // camera width x height (e.g. 2048 x 2048, 2560 x 1600)
  uint64_t max_traced_pixels = 16u << 20;        // RenderMasks: DECAL pixels traced, summed over anchors
  uint64_t keep_buffers_pixels = 1u << 20;       // buffers of larger frames are freed after the call
};

class AnchorEngine {
 public:
  // Opens the store and rebuilds every stored scene. Throws StoreError or MeshError (naming the scene
  // and object) when the stored state cannot be restored.
  explicit AnchorEngine(EngineOptions options);
  ~AnchorEngine();

  grpc::Status CreateScene(const v1::CreateSceneRequest& req, v1::Scene* out);
  grpc::Status GetScene(const v1::GetSceneRequest& req, v1::Scene* out);
  grpc::Status ListScenes(const v1::ListScenesRequest& req, v1::ListScenesResponse* out);
  grpc::Status DeleteScene(const v1::DeleteSceneRequest& req, v1::DeleteSceneResponse* out);
  grpc::Status AddObject(const v1::AddObjectRequest& req, v1::Scene* out);
  grpc::Status SetObjectPoses(const v1::SetObjectPosesRequest& req, v1::Scene* out);
  grpc::Status SetStage(const v1::SetStageRequest& req, v1::Scene* out);

  grpc::Status CreateAnchor(const v1::CreateAnchorRequest& req, v1::Anchor* out);
  grpc::Status GetAnchor(const v1::GetAnchorRequest& req, v1::Anchor* out);
  grpc::Status ListAnchors(const v1::ListAnchorsRequest& req, v1::ListAnchorsResponse* out);
  grpc::Status UpdateAnchor(const v1::UpdateAnchorRequest& req, v1::Anchor* out);
  grpc::Status DeleteAnchor(const v1::DeleteAnchorRequest& req, v1::DeleteAnchorResponse* out);

  grpc::Status Raycast(const v1::RaycastRequest& req, v1::RaycastResponse* out);
  // `cancelled` (optional) is polled while masks are traced: a cancelled or expired call stops
  // within a few milliseconds and answers CANCELLED.
  grpc::Status RenderMasks(const v1::RenderMasksRequest& req, v1::RenderMasksResponse* out,
                           const std::function<bool()>& cancelled = {});

  // WatchAnchors support. Opens a watch on the request's scene: either a resume (the request's
  // stream_id and resume_after_sequence name events the scene's journal still holds; *first_events
  // stays empty) or a fresh snapshot (RESYNC when a resume was asked for and cannot be served, one
  // SNAPSHOT per anchor, SYNCED). *journal and *sequence are where the watcher reads on from.
  grpc::Status OpenWatch(const v1::WatchAnchorsRequest& req, std::vector<v1::AnchorEvent>* first_events,
                         std::shared_ptr<const EventJournal>* journal, uint64_t* sequence);
  // Ends every watch (their journals report kShutdown) and refuses new ones.
  void Shutdown();
  bool shutting_down() const;

  const EngineOptions& options() const { return options_; }

 private:
  struct SceneState;
  // A scene held locked for the length of one call; empty when the scene does not exist (or was
  // deleted while the caller waited for it).
  struct LockedScene {
    std::shared_ptr<SceneState> state;
    std::unique_lock<std::mutex> lock;
    explicit operator bool() const { return state != nullptr; }
    SceneState* operator->() const { return state.get(); }
  };
  LockedScene lock_scene(const std::string& scene_id) const;
  LockedScene lock_scene_of_anchor(const std::string& anchor_id, std::string* scene_id) const;
  grpc::Status load_object(const v1::SceneObject& object, const std::string& field, StoredObject* stored,
                           std::shared_ptr<const projection::TriMesh>* mesh, std::string* upload);
  std::shared_ptr<EventJournal> new_journal();
  grpc::Status check_image_size(const v1::Intrinsics& k, const std::string& field) const;

  EngineOptions options_;
  AnchorStore store_;
  projection::MeshCache meshes_;

  mutable std::shared_mutex scenes_mutex_;
  std::map<std::string, std::shared_ptr<SceneState>> scenes_;
  mutable std::mutex anchor_index_mutex_;  // innermost lock
  std::unordered_map<std::string, std::string> scene_by_anchor_;

  const std::string incarnation_;            // random per engine: stream ids never repeat across runs
  std::atomic<uint64_t> journals_created_{0};
  std::atomic<bool> shutdown_{false};
};

}  // namespace spacevla::anchor_server
