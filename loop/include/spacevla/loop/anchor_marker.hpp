// Keeps one anchor-server scene in step with one Simulator episode, the way the product marks a
// policy's frames: at every control step the server re-projects the stored 3D anchors through the
// current camera (with occlusion) and composites green (grasp) / blue (place) masks into the frame.
//
//   AnchorMarker     creates the scene (table + the episode's object) and the two anchors,
//                    object-relative (the grasp anchor on the object at the affordance's grasp site,
//                    +z its approach; the place anchor on the table), then marks each observation.
//                    When the episode runner's stage turns POST_GRASP (the task monitor reported the
//                    grasp done) it sets the scene's stage, so the server retires the grasp anchor and
//                    later frames carry only the place mask (paper §3.1).
// The episode runner (episode_runner.hpp) drives it: begin after the reset, mark before every act,
// end after the episode.
#pragma once

#include <functional>
#include <string>

#include <opencv2/core.hpp>

#include "spacevla/loop/anchor_client.hpp"
#include "spacevla/policy/policy_input.hpp"
#include "spacevla/sim_backend/simulator.hpp"

namespace spacevla::loop {

// The instructions of docs/DESIGN.md §6: with anchors, and for the no-anchor baseline.
inline constexpr const char* kAnchorInstruction =
    "Pick up the object by the green region and place it on the blue region.";
inline constexpr const char* kNoAnchorInstruction = "Pick up the object and place it on the table.";

// "decal" | "disk" | "fixed"; throws std::invalid_argument "--mode: ..." naming the accepted ones.
v1::MaskMode parse_mask_mode(const std::string& name);

// The anchor-server scene of a tabletop episode: "table" (asset table, at the table frame) and
// "object" (the episode's object asset at T_world_object).
v1::CreateSceneRequest tabletop_scene_request(const std::string& scene_id, const std::string& object_asset,
                                              const Eigen::Isometry3d& T_world_object);

// "ghost" | "hide" | "solid"; throws std::invalid_argument "--hidden: ..." naming the accepted ones.
v1::HiddenPolicy parse_hidden_policy(const std::string& name);

struct MarkerOptions {
  v1::MaskMode mode = v1::DECAL;
  double alpha = 0.5;
  v1::HiddenPolicy hidden = v1::GHOST;  // how the hidden part of an anchor is drawn
};

class AnchorMarker {
 public:
  // `scene_id` must be free on the server or owned by this marker's earlier episodes (begin()
  // replaces it). The client must outlive the marker.
  AnchorMarker(AnchorClient& client, std::string scene_id, MarkerOptions options = {});

  // Creates (replacing) the scene and the episode's two anchors. Throws RpcError.
  void begin(const sim_backend::EpisodeInfo& episode, const sim_backend::Simulator& sim);
  // The ids the next begin() asks the server to give the two anchors (CreateAnchorRequest.anchor_id:
  // [A-Za-z0-9_.-]{1,64}, unique on the server); empty: the server picks (random) ids. collect derives
  // them from the episode's seed, so that its files are the same bytes whenever they are recorded.
  void set_anchor_ids(std::string grasp_id, std::string place_id) {
    grasp_id_ = std::move(grasp_id);
    place_id_ = std::move(place_id);
  }
  // Marks one observation into `marked` (RGB, the frame's size); when `stage` first is POST_GRASP it
  // first moves the scene there (the stage only moves forward within an episode). `masks` receives
  // the server's per-anchor mask annotations. Throws RpcError (or std::runtime_error for a reply of
  // the wrong size).
  // When the observation carries depth (EpisodeConfig::want_depth) it goes with the request, so the
  // robot arm and gripper hide the marks behind them (the server's ray scene holds only the table and
  // the object).
  void mark(const sim_backend::SimObservation& obs, policy::TaskStage stage, cv::Mat3b* marked,
            v1::RenderMasksResponse* masks);
  // Deletes the scene (and its anchors). Safe to call twice.
  void end();
  // The deadline of every call this marker makes over gRPC (0: the client's own).
  void set_call_deadline(std::chrono::milliseconds deadline) { deadline_ = deadline; }

  const v1::Anchor& grasp_anchor() const { return grasp_; }
  const v1::Anchor& place_anchor() const { return place_; }
  const std::string& scene_id() const { return scene_id_; }
  // The RenderMasks request of the last mark() (benchmarks replay it).
  const v1::RenderMasksRequest& last_request() const { return request_; }

 private:
  AnchorClient& client_;
  std::string scene_id_;
  MarkerOptions options_;
  v1::Anchor grasp_, place_;
  std::string grasp_id_, place_id_;  // requested for the next begin(); empty: the server's choice
  v1::RenderMasksRequest request_;  // reused: only poses, camera and pixels change per step
  bool active_ = false;
  bool post_grasp_ = false;
  bool first_frame_ = true;
  std::chrono::milliseconds deadline_{0};
};

}  // namespace spacevla::loop
