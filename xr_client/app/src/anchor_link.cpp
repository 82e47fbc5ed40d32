#include "spacevla/xr_client/anchor_link.hpp"

namespace spacevla::xr_client {
namespace {

v1::Vec3 vec3(const Eigen::Vector3d& p) {
  v1::Vec3 v;
  v.set_x(p.x());
  v.set_y(p.y());
  v.set_z(p.z());
  return v;
}
Eigen::Vector3d eig(const v1::Vec3& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

bool is_transport_failure(const grpc::Status& s) {
  return s.error_code() == grpc::UNAVAILABLE || s.error_code() == grpc::DEADLINE_EXCEEDED;
}

AnchorLink::AnchorLink(LinkOptions options) : options_(std::move(options)) {
  grpc::ChannelArguments args;
  // A restarted server should be found again within a frame or two of reconnect attempts, not after
  // gRPC's default exponential backoff (up to 120 s).
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 500);
  channel_ = grpc::CreateCustomChannel(options_.address, grpc::InsecureChannelCredentials(), args);
  stub_ = v1::AnchorService::NewStub(channel_);
}

AnchorLink::~AnchorLink() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
    if (watch_ctx_) watch_ctx_->TryCancel();
  }
  changed_cv_.notify_all();
  if (watch_thread_.joinable()) watch_thread_.join();
}

void AnchorLink::prepare(grpc::ClientContext* ctx, std::chrono::milliseconds deadline) const {
  ctx->set_deadline(std::chrono::system_clock::now() + deadline);
  if (!options_.token.empty()) ctx->AddMetadata("authorization", "Bearer " + options_.token);
}

grpc::Status AnchorLink::note(const grpc::Status& s) {
  available_ = !is_transport_failure(s);
  return s;
}

grpc::Status AnchorLink::check_scene() {
  grpc::ClientContext ctx;
  prepare(&ctx, options_.edit_deadline);
  v1::GetSceneRequest req;
  req.set_scene_id(options_.scene_id);
  v1::Scene scene;
  return note(stub_->GetScene(&ctx, req, &scene));
}

grpc::Status AnchorLink::get_scene(v1::Scene* out) {
  grpc::ClientContext ctx;
  prepare(&ctx, options_.edit_deadline);
  v1::GetSceneRequest req;
  req.set_scene_id(options_.scene_id);
  return note(stub_->GetScene(&ctx, req, out));
}

grpc::Status AnchorLink::raycast(const Eigen::Vector3d& origin_world, const Eigen::Vector3d& direction_world,
                                 std::optional<RayHit>* hit) {
  grpc::ClientContext ctx;
  prepare(&ctx, options_.frame_deadline);
  v1::RaycastRequest req;
  req.set_scene_id(options_.scene_id);
  *req.mutable_origin_world() = vec3(origin_world);
  *req.mutable_direction_world() = vec3(direction_world);
  v1::RaycastResponse resp;
  const grpc::Status s = note(stub_->Raycast(&ctx, req, &resp));
  hit->reset();
  if (s.ok() && resp.hit()) {
    *hit = RayHit{resp.object_id(), eig(resp.p_world()), eig(resp.p_object()), resp.distance_m()};
  }
  return s;
}

grpc::Status AnchorLink::create_anchor(v1::AnchorKind kind, const Eigen::Vector3d& origin_world,
                                       const Eigen::Vector3d& direction_world, double radius_m,
                                       const std::string& author, v1::Anchor* out) {
  grpc::ClientContext ctx;
  prepare(&ctx, options_.edit_deadline);
  v1::CreateAnchorRequest req;
  req.set_scene_id(options_.scene_id);
  req.set_kind(kind);
  req.set_radius_m(radius_m);
  req.set_author(author);
  *req.mutable_ray()->mutable_origin_world() = vec3(origin_world);
  *req.mutable_ray()->mutable_direction_world() = vec3(direction_world);
  return note(stub_->CreateAnchor(&ctx, req, out));
}

grpc::Status AnchorLink::delete_anchor(const std::string& anchor_id) {
  grpc::ClientContext ctx;
  prepare(&ctx, options_.edit_deadline);
  v1::DeleteAnchorRequest req;
  req.set_anchor_id(anchor_id);
  v1::DeleteAnchorResponse resp;
  return note(stub_->DeleteAnchor(&ctx, req, &resp));
}

void AnchorLink::start_watch() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (watch_thread_.joinable() || stopping_) return;
  watch_thread_ = std::thread([this] { watch_loop(); });
}

void AnchorLink::watch_loop() {
  while (true) {
    grpc::ClientContext ctx;
    if (!options_.token.empty()) ctx.AddMetadata("authorization", "Bearer " + options_.token);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stopping_) return;
      watch_ctx_ = &ctx;
    }
    v1::WatchAnchorsRequest req;
    req.set_scene_id(options_.scene_id);
    auto reader = stub_->WatchAnchors(&ctx, req);
    v1::AnchorEvent ev;
    while (reader->Read(&ev)) {
      watch_connected_ = true;
      std::lock_guard<std::mutex> lock(mutex_);
      switch (ev.type()) {
        case v1::AnchorEvent::SNAPSHOT:
        case v1::AnchorEvent::CREATED: {
          const bool known = watched_.count(ev.anchor().anchor_id()) > 0;
          watched_[ev.anchor().anchor_id()] = ev.anchor();
          if (!known) changes_.push_back({WatchedChange::kAppeared, ev.anchor()});
          break;
        }
        case v1::AnchorEvent::UPDATED:
          watched_[ev.anchor().anchor_id()] = ev.anchor();
          changes_.push_back({WatchedChange::kChanged, ev.anchor()});
          break;
        case v1::AnchorEvent::DELETED:
          watched_.erase(ev.anchor().anchor_id());
          changes_.push_back({WatchedChange::kRemoved, ev.anchor()});
          break;
        case v1::AnchorEvent::STAGE_CHANGED:
          changes_.push_back({WatchedChange::kStage, ev.anchor()});
          break;
        default: break;
      }
      changed_cv_.notify_all();
    }
    reader->Finish();
    watch_connected_ = false;
    std::unique_lock<std::mutex> lock(mutex_);
    watch_ctx_ = nullptr;
    // Disconnected: the view is unknown until the next snapshot re-fills it.
    watched_.clear();
    changed_cv_.notify_all();
    if (changed_cv_.wait_for(lock, options_.watch_retry, [this] { return stopping_; })) return;
  }
}

std::map<std::string, v1::Anchor> AnchorLink::watched() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return watched_;
}

bool AnchorLink::wait_watched(const std::string& anchor_id, bool present, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  return changed_cv_.wait_for(lock, timeout, [&] { return (watched_.count(anchor_id) > 0) == present; });
}

std::deque<WatchedChange> AnchorLink::take_changes() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::deque<WatchedChange> out;
  out.swap(changes_);
  return out;
}

}  // namespace spacevla::xr_client
