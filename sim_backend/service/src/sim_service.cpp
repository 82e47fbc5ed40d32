#include "spacevla/sim_backend/sim_service.hpp"

#include <cstring>
#include <vector>

#include "spacevla/wire/convert.hpp"

namespace spacevla::sim_backend {

using grpc::Status;
using grpc::StatusCode;

namespace {

void raw_image(const cv::Mat& mat, v1::Image::Encoding encoding, v1::Image* out) {
  out->set_width(static_cast<uint32_t>(mat.cols));
  out->set_height(static_cast<uint32_t>(mat.rows));
  out->set_encoding(encoding);
  const size_t row_bytes = mat.cols * mat.elemSize();
  std::string* data = out->mutable_data();
  data->resize(row_bytes * mat.rows);
  for (int r = 0; r < mat.rows; ++r) std::memcpy(&(*data)[r * row_bytes], mat.ptr(r), row_bytes);
}

CameraMotion motion_from_proto(v1::CameraMotion m) {
  switch (m) {
    case v1::ORBIT: return CameraMotion::kOrbit;
    case v1::JITTER: return CameraMotion::kJitter;
    case v1::SCRIPTED: return CameraMotion::kScripted;
    default: return CameraMotion::kStatic;
  }
}

}  // namespace

void to_proto(const Simulator& sim, v1::Observation* out) {
  const SimObservation& obs = sim.observation();
  raw_image(obs.frame.rgb, v1::Image::RAW_RGB8, out->mutable_rgb());
  if (!obs.frame.depth_m.empty()) raw_image(obs.frame.depth_m, v1::Image::RAW_DEPTH32F, out->mutable_depth());
  if (!obs.frame.body_id.empty()) {
    // 0 background, 1 the task object, 2 the table, 3 the robot (sim.proto).
    const mjModel* m = sim.model();
    cv::Mat1b labels(obs.frame.body_id.size(), uint8_t{0});
    for (int r = 0; r < labels.rows; ++r) {
      for (int c = 0; c < labels.cols; ++c) {
        const int body = obs.frame.body_id(r, c);
        if (body < 0) continue;
        const int root = m->body_rootid[body];
        labels(r, c) = body == sim.indices().object_body ? 1 : body == sim.indices().table_body ? 2 : root != 0 ? 3 : 0;
      }
    }
    raw_image(labels, v1::Image::RAW_GRAY8, out->mutable_segmentation());
  }
  wire::to_proto(obs.camera, out->mutable_camera());
  out->mutable_camera()->set_name("sim");
  v1::ObjectState* object = out->add_objects();
  object->set_object_id(sim.episode().object);
  wire::to_proto(obs.T_world_object, object->mutable_t_world_object());
  v1::RobotState* robot = out->mutable_robot();
  for (double q : obs.joint_positions_rad) robot->add_joint_positions_rad(q);
  wire::to_proto(obs.T_world_tcp, robot->mutable_t_world_tcp());
  robot->set_gripper_opening(obs.gripper_opening);
  v1::TaskEvents* e = out->mutable_events();
  e->set_grasped(obs.events.grasped);
  e->set_grasp_success(obs.events.grasp_success);
  e->set_released(obs.events.released);
  e->set_place_success(obs.events.place_success);
  e->set_done(obs.events.done);
  e->set_timed_out(obs.events.timed_out);
  e->set_grasp_distance_m(obs.events.grasp_distance_m);
  e->set_place_distance_m(obs.events.place_distance_m);
  e->set_grasp_done(obs.events.grasp_done);
  e->set_placed(obs.events.placed);
  e->set_dropped(obs.events.dropped);
  out->set_time_s(obs.time_s);
  out->set_step_index(static_cast<uint32_t>(obs.step_index));
  const EpisodeInfo& ep = sim.episode();
  v1::EpisodeInfo* info = out->mutable_episode();
  info->set_object(ep.object);
  info->set_grasp_affordance(ep.affordance);
  wire::to_proto(ep.T_object_grasp, info->mutable_t_object_grasp());
  info->set_grasp_radius_m(ep.anchors.grasp_radius_m);
  wire::to_proto(ep.anchors.p_world_place, info->mutable_p_world_place());
  info->set_place_radius_m(ep.anchors.place_radius_m);
  info->set_seed(ep.seed);
}

Status SimServiceImpl::Reset(grpc::ServerContext*, const v1::ResetRequest* req, v1::Observation* out) {
  if (!v1::CameraMotion_IsValid(req->camera_motion())) {
    return Status(StatusCode::INVALID_ARGUMENT, "camera_motion: " + std::to_string(req->camera_motion()) + " is not a CameraMotion");
  }
  if (req->object().size() > 64 || req->grasp_affordance().size() > 64) {
    return Status(StatusCode::INVALID_ARGUMENT, std::string(req->object().size() > 64 ? "object" : "grasp_affordance") +
                                                    ": longer than 64 characters");
  }
  EpisodeConfig config;
  config.seed = req->seed();
  config.object = req->object();
  config.affordance = req->grasp_affordance();
  config.camera_motion = motion_from_proto(req->camera_motion());
  if (req->camera_path_size() > static_cast<int>(kMaxCameraPathPoints)) {
    return Status(StatusCode::INVALID_ARGUMENT, "camera_path: " + std::to_string(req->camera_path_size()) +
                                                    " points is over the limit of " + std::to_string(kMaxCameraPathPoints));
  }
  for (const v1::CameraPathPoint& p : req->camera_path()) {
    config.camera_path.push_back({wire::from_proto(p.eye_world()), wire::from_proto(p.target_world())});
  }
  // The image size is checked on the wire's values (a uint32 is reported as sent), and against what
  // one observation may weigh, before the episode is touched.
  const uint64_t width = req->image_width() == 0 ? 224 : req->image_width();
  const uint64_t height = req->image_height() == 0 ? 224 : req->image_height();
  if (width < 16 || width > 4096 || height < 16 || height > 4096) {
    return Status(StatusCode::INVALID_ARGUMENT, "image_width x image_height: " + std::to_string(width) + "x" +
                                                    std::to_string(height) + " is outside [16, 4096]");
  }
  const uint64_t bytes_per_pixel = 3 + (req->want_depth() ? 4 : 0) + (req->want_segmentation() ? 1 : 0);
  const uint64_t observation_bytes = width * height * bytes_per_pixel + 64 * 1024;  // + state, camera, framing
  if (observation_bytes > max_message_bytes_) {
    return Status(StatusCode::INVALID_ARGUMENT,
                  "image_width x image_height: " + std::to_string(width) + "x" + std::to_string(height) + " with" +
                      (req->want_depth() ? "" : "out") + " depth and with" + (req->want_segmentation() ? "" : "out") +
                      " segmentation makes observations of about " + std::to_string(observation_bytes >> 20) +
                      " MiB, over this server's message limit of " + std::to_string(max_message_bytes_ >> 20) + " MiB");
  }
  config.width = static_cast<int>(width);
  config.height = static_cast<int>(height);
  config.want_depth = req->want_depth();
  config.want_segmentation = req->want_segmentation();
  std::lock_guard<std::mutex> lock(mutex_);
  try {
    sim_.reset(config);
  } catch (const std::invalid_argument& e) {
    return Status(StatusCode::INVALID_ARGUMENT, e.what());
  } catch (const std::exception& e) {
    return Status(StatusCode::INTERNAL, std::string("reset failed: ") + e.what());
  }
  to_proto(sim_, out);
  return Status::OK;
}

Status SimServiceImpl::Step(grpc::ServerContext*, const v1::StepRequest* req, v1::Observation* out) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!sim_.has_episode()) return Status(StatusCode::FAILED_PRECONDITION, "Step before Reset: no episode");
  const std::vector<double> action(req->action().values().begin(), req->action().values().end());
  try {
    sim_.step(action.data(), action.size());
  } catch (const std::invalid_argument& e) {
    return Status(StatusCode::INVALID_ARGUMENT, std::string("action.values: ") + e.what());
  }
  to_proto(sim_, out);
  return Status::OK;
}

Status SimServiceImpl::GetObservation(grpc::ServerContext*, const v1::GetObservationRequest*, v1::Observation* out) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!sim_.has_episode()) return Status(StatusCode::FAILED_PRECONDITION, "GetObservation before Reset: no episode");
  to_proto(sim_, out);
  return Status::OK;
}

}  // namespace spacevla::sim_backend
