#include "spacevla/loop/anchor_marker.hpp"

#include <cstring>
#include <stdexcept>

#include "spacevla/projection/pose.hpp"
#include "spacevla/sim_backend/tabletop.hpp"
#include "spacevla/wire/convert.hpp"

namespace spacevla::loop {

namespace pj = spacevla::projection;
namespace sb = spacevla::sim_backend;
using Stub = v1::AnchorService::Stub;

namespace {

constexpr const char* kTableId = "table";
constexpr const char* kObjectId = "object";

pj::Isometry3d table_pose() {
  return pj::make_pose(pj::Vector3d(sb::kTableFramePos[0], sb::kTableFramePos[1], sb::kTableFramePos[2]),
                       pj::Quaterniond::Identity());
}

}  // namespace

v1::MaskMode parse_mask_mode(const std::string& mode) {
  if (mode == "decal") return v1::DECAL;
  if (mode == "disk") return v1::DISK;
  if (mode == "fixed") return v1::FIXED;
  throw std::invalid_argument("--mode: '" + mode + "' is not decal, disk or fixed");
}

v1::HiddenPolicy parse_hidden_policy(const std::string& name) {
  if (name == "ghost") return v1::GHOST;
  if (name == "hide") return v1::HIDE;
  if (name == "solid") return v1::SOLID;
  throw std::invalid_argument("--hidden: '" + name + "' is not ghost, hide or solid");
}

v1::CreateSceneRequest tabletop_scene_request(const std::string& scene_id, const std::string& object_asset,
                                              const Eigen::Isometry3d& T_world_object) {
  v1::CreateSceneRequest create;
  create.set_scene_id(scene_id);
  v1::SceneObject* table = create.add_objects();
  table->set_object_id(kTableId);
  table->set_asset("table");
  wire::to_proto(table_pose(), table->mutable_t_world_object());
  v1::SceneObject* object = create.add_objects();
  object->set_object_id(kObjectId);
  object->set_asset(object_asset);
  wire::to_proto(T_world_object, object->mutable_t_world_object());
  return create;
}

AnchorMarker::AnchorMarker(AnchorClient& client, std::string scene_id, MarkerOptions options)
    : client_(client), scene_id_(std::move(scene_id)), options_(options) {
  request_.set_scene_id(scene_id_);
  request_.set_mode(options_.mode);
  request_.set_hidden(options_.hidden);
  request_.mutable_overlay()->set_alpha(options_.alpha);
  request_.mutable_rgb()->set_encoding(v1::Image::RAW_RGB8);
  v1::ObjectState* object = request_.add_object_poses();
  object->set_object_id(kObjectId);
}

void AnchorMarker::begin(const sb::EpisodeInfo& episode, const sb::Simulator& sim) {
  active_ = true;  // so end() deletes the scene, ours or one left over under this id
  end();
  const v1::CreateSceneRequest create =
      tabletop_scene_request(scene_id_, episode.object, sim.observation().T_world_object);
  client_.call<v1::CreateSceneRequest, v1::Scene>("CreateScene", &Stub::CreateScene, create, deadline_);
  active_ = true;

  // The user's two clicks, as the server stores them: object-relative poses with +z the surface
  // normal. Grasp: the affordance's grasp site on the object (its z is the approach, outward).
  // Place: on the table top, normal up.
  auto create_anchor = [this](v1::AnchorKind kind, double radius_m, const char* parent,
                              const pj::Isometry3d& T_parent_anchor, const std::string& anchor_id) {
    v1::CreateAnchorRequest req;
    req.set_scene_id(scene_id_);
    req.set_anchor_id(anchor_id);
    req.set_kind(kind);
    req.set_radius_m(radius_m);
    req.set_author("expert");
    req.mutable_explicit_pose()->set_parent_object_id(parent);
    wire::to_proto(T_parent_anchor, req.mutable_explicit_pose()->mutable_t_parent_anchor());
    return client_.call<v1::CreateAnchorRequest, v1::Anchor>("CreateAnchor", &Stub::CreateAnchor, req, deadline_);
  };
  grasp_ = create_anchor(v1::GRASP, episode.anchors.grasp_radius_m, kObjectId, episode.T_object_grasp, grasp_id_);
  const pj::Isometry3d T_world_place = pj::make_pose(episode.anchors.p_world_place, pj::Quaterniond::Identity());
  place_ = create_anchor(v1::PLACE, episode.anchors.place_radius_m, kTableId,
                         pj::Isometry3d(table_pose().inverse() * T_world_place), place_id_);
  post_grasp_ = false;
  first_frame_ = true;
}

void AnchorMarker::mark(const sb::SimObservation& obs, policy::TaskStage stage, cv::Mat3b* marked,
                        v1::RenderMasksResponse* masks) {
  if (!active_) throw std::logic_error("AnchorMarker::mark before begin");
  if (stage == policy::TaskStage::kPostGrasp && !post_grasp_) {
    v1::SetStageRequest set_stage;
    set_stage.set_scene_id(scene_id_);
    set_stage.set_stage(v1::POST_GRASP);
    client_.call<v1::SetStageRequest, v1::Scene>("SetStage", &Stub::SetStage, set_stage, deadline_);
    post_grasp_ = true;
  }
  const cv::Mat3b& rgb = obs.frame.rgb;
  wire::to_proto(obs.camera, request_.mutable_camera());
  wire::to_proto(obs.T_world_object, request_.mutable_object_poses(0)->mutable_t_world_object());
  v1::Image* image = request_.mutable_rgb();
  image->set_width(static_cast<uint32_t>(rgb.cols));
  image->set_height(static_cast<uint32_t>(rgb.rows));
  image->set_data(rgb.data, rgb.total() * 3);  // Mat3b rows are contiguous (the renderer allocates them)
  const cv::Mat1f& depth = obs.frame.depth_m;  // metres along the optical axis (renderer.hpp), +inf = nothing
  if (!depth.empty()) {
    v1::Image* d = request_.mutable_depth();
    d->set_width(static_cast<uint32_t>(depth.cols));
    d->set_height(static_cast<uint32_t>(depth.rows));
    d->set_encoding(v1::Image::RAW_DEPTH32F);
    d->set_data(depth.data, depth.total() * sizeof(float));
  } else {
    request_.clear_depth();
  }
  request_.set_recapture_fixed(first_frame_);   // FIXED masks: captured on the episode's first frame
  first_frame_ = false;
  *masks = client_.call<v1::RenderMasksRequest, v1::RenderMasksResponse>("RenderMasks", &Stub::RenderMasks, request_,
                                                                      deadline_);
  const std::string& pixels = masks->composited().data();
  if (pixels.size() != rgb.total() * 3) {
    throw std::runtime_error("RenderMasks returned a " + std::to_string(pixels.size()) + "-byte frame, expected " +
                             std::to_string(rgb.total() * 3));
  }
  marked->create(rgb.rows, rgb.cols);
  std::memcpy(marked->data, pixels.data(), pixels.size());
}

void AnchorMarker::end() {
  if (!active_) return;
  active_ = false;
  v1::DeleteSceneRequest del;
  del.set_scene_id(scene_id_);
  try {
    client_.call<v1::DeleteSceneRequest, v1::DeleteSceneResponse>("DeleteScene", &Stub::DeleteScene, del, deadline_);
  } catch (const RpcError& e) {
    if (e.code != grpc::StatusCode::NOT_FOUND) throw;
  }
}

}  // namespace spacevla::loop
