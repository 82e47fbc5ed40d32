// The XR client's connection to the anchor server: per-frame Raycast, CreateAnchor by ray,
// DeleteAnchor, and a WatchAnchors stream that keeps a live view of the scene's anchors (anchors other
// clients create appear here). Every call has a deadline; a server that goes away is reported as
// `available() == false` and the channel reconnects by itself (short backoff), the watch stream is
// re-opened until stop.
#pragma once

#include <grpcpp/grpcpp.h>
#include <Eigen/Core>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "spacevla/wire/status_name.hpp"
#include "spacevla/v1/anchor.grpc.pb.h"

namespace spacevla::xr_client {

struct RayHit {
  std::string object_id;
  Eigen::Vector3d p_world{0, 0, 0};
  Eigen::Vector3d p_object{0, 0, 0};
  double distance_m = 0.0;
};

struct LinkOptions {
  std::string address = "127.0.0.1:50051";
  std::string token;                                         // bearer token, empty = none
  std::string scene_id = "demo";
  std::chrono::milliseconds frame_deadline{250};             // Raycast: inside the frame loop
  std::chrono::milliseconds edit_deadline{3000};             // CreateAnchor / DeleteAnchor / GetScene
  std::chrono::milliseconds watch_retry{200};                // between WatchAnchors attempts
};

// One change seen on the watch stream, for the application to report on its own thread.
struct WatchedChange {
  enum Type { kAppeared, kChanged, kRemoved, kStage } type;
  v1::Anchor anchor;
};

class AnchorLink {
 public:
  explicit AnchorLink(LinkOptions options);
  ~AnchorLink();
  AnchorLink(const AnchorLink&) = delete;
  AnchorLink& operator=(const AnchorLink&) = delete;

  // The scene exists (OK), the server is unreachable (UNAVAILABLE / DEADLINE_EXCEEDED), or another error.
  grpc::Status check_scene();
  // The scene itself (objects and their current poses).
  grpc::Status get_scene(v1::Scene* out);
  // Casts a world ray; *hit is empty on a miss. Non-OK status when the call failed.
  grpc::Status raycast(const Eigen::Vector3d& origin_world, const Eigen::Vector3d& direction_world,
                       std::optional<RayHit>* hit);
  grpc::Status create_anchor(v1::AnchorKind kind, const Eigen::Vector3d& origin_world,
                             const Eigen::Vector3d& direction_world, double radius_m, const std::string& author,
                             v1::Anchor* out);
  grpc::Status delete_anchor(const std::string& anchor_id);

  // Starts the WatchAnchors thread (idempotent).
  void start_watch();
  // Copy of the anchors the watch stream currently shows, by id (empty while disconnected).
  std::map<std::string, v1::Anchor> watched() const;
  // Waits (up to `timeout`) until the watch view holds / no longer holds `anchor_id`.
  bool wait_watched(const std::string& anchor_id, bool present, std::chrono::milliseconds timeout) const;
  // Changes since the last call (the watch thread queues, the frame loop drains).
  std::deque<WatchedChange> take_changes();
  bool watch_connected() const { return watch_connected_; }

  // Whether the last call reached the server.
  bool available() const { return available_; }
  const LinkOptions& options() const { return options_; }

 private:
  void prepare(grpc::ClientContext* ctx, std::chrono::milliseconds deadline) const;
  grpc::Status note(const grpc::Status& s);
  void watch_loop();

  LinkOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::AnchorService::Stub> stub_;
  std::atomic<bool> available_{true};

  mutable std::mutex mutex_;
  mutable std::condition_variable changed_cv_;
  std::map<std::string, v1::Anchor> watched_;
  std::deque<WatchedChange> changes_;
  std::atomic<bool> watch_connected_{false};
  bool stopping_ = false;
  grpc::ClientContext* watch_ctx_ = nullptr;  // under mutex_: cancelled on stop
  std::thread watch_thread_;
};

using wire::status_code_name;  // "UNAVAILABLE" etc.
// Unreachable or timed out, as opposed to a request the server refused.
bool is_transport_failure(const grpc::Status& s);

}  // namespace spacevla::xr_client
