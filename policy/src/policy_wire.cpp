#include "spacevla/policy/policy_wire.hpp"

#include <cmath>
#include <algorithm>
#include <cstring>
#include <limits>

#include "spacevla/projection/camera.hpp"
#include "spacevla/projection/image_io.hpp"
#include "spacevla/wire/convert.hpp"

namespace spacevla::policy {

namespace {

namespace pj = spacevla::projection;

std::string encoding_name(int e) {
  return wire::enum_text(v1::Image::Encoding_IsValid(e) ? v1::Image::Encoding_Name(static_cast<v1::Image::Encoding>(e)) : "", e);
}

std::string check_size(const v1::Image& image, const std::string& field, const InputLimits& limits) {
  const std::uint64_t w = image.width(), h = image.height();
  if (w == 0 || h == 0) return field + ": size " + std::to_string(w) + " x " + std::to_string(h) + " is empty";
  if (w > static_cast<std::uint64_t>(pj::kMaxImageSide) || h > static_cast<std::uint64_t>(pj::kMaxImageSide))
    return field + ": size " + std::to_string(w) + " x " + std::to_string(h) + " has a side over " + std::to_string(pj::kMaxImageSide);
  if (w * h > limits.max_image_pixels)
    return field + ": size " + std::to_string(w) + " x " + std::to_string(h) + " is " + std::to_string(w * h) +
           " pixels, over the limit of " + std::to_string(limits.max_image_pixels);
  return {};
}

std::string rgb_from_proto(const v1::Image& image, const InputLimits& limits, cv::Mat3b* out) {
  if (std::string e = check_size(image, "image", limits); !e.empty()) return e;
  const int w = static_cast<int>(image.width()), h = static_cast<int>(image.height());
  if (image.encoding() == v1::Image::RAW_RGB8) {
    const std::size_t expected = static_cast<std::size_t>(w) * h * 3;
    if (image.data().size() != expected)
      return "image.data: " + std::to_string(image.data().size()) + " bytes, expected " + std::to_string(w) + " x " +
             std::to_string(h) + " x 3 = " + std::to_string(expected) + " for RAW_RGB8";
    out->create(h, w);
    std::memcpy(out->data, image.data().data(), expected);
    return {};
  }
  if (image.encoding() == v1::Image::PNG) {
    cv::Size size;
    try {
      size = pj::png_size(image.data());
    } catch (const std::exception& e) {
      return std::string("image.data: not a PNG (") + e.what() + ")";
    }
    if (size.width != w || size.height != h)
      return "image.data: the PNG is " + std::to_string(size.width) + " x " + std::to_string(size.height) +
             ", but image.width x image.height say " + std::to_string(w) + " x " + std::to_string(h);
    try {
      *out = pj::decode_png_rgb(image.data());
    } catch (const std::exception& e) {
      return std::string("image.data: the PNG does not decode (") + e.what() + ")";
    }
    if (out->cols != w || out->rows != h) return "image.data: the PNG decodes to another size than its header's";
    return {};
  }
  return "image.encoding: " + encoding_name(image.encoding()) + " is not an RGB encoding (RAW_RGB8 or PNG)";
}

std::string depth_from_proto(const v1::Image& depth, const cv::Size& rgb_size, cv::Mat1f* out) {
  if (depth.encoding() != v1::Image::RAW_DEPTH32F)
    return "depth.encoding: " + encoding_name(depth.encoding()) + " is not RAW_DEPTH32F";
  if (static_cast<int>(depth.width()) != rgb_size.width || static_cast<int>(depth.height()) != rgb_size.height)
    return "depth: size " + std::to_string(depth.width()) + " x " + std::to_string(depth.height()) +
           " differs from the image's " + std::to_string(rgb_size.width) + " x " + std::to_string(rgb_size.height);
  const std::size_t n = static_cast<std::size_t>(rgb_size.width) * rgb_size.height;
  if (depth.data().size() != n * 4)
    return "depth.data: " + std::to_string(depth.data().size()) + " bytes, expected " + std::to_string(n * 4) +
           " (width x height float32) for RAW_DEPTH32F";
  out->create(rgb_size);
  std::memcpy(out->data, depth.data().data(), n * 4);  // little-endian host (x86-64, aarch64)
  for (std::size_t i = 0; i < n; ++i) {
    const float d = reinterpret_cast<const float*>(out->data)[i];
    if (std::isnan(d) || d < 0)
      return "depth.data: pixel " + std::to_string(i) + " (row " + std::to_string(i / rgb_size.width) + ", column " +
             std::to_string(i % rgb_size.width) + ") = " + std::to_string(d) + " is not a depth (>= 0 m or +inf)";
  }
  return {};
}

bool only_whitespace(const std::string& s) {
  for (char c : s)
    if (!std::isspace(static_cast<unsigned char>(c))) return false;
  return true;
}

std::string action_from_proto(const v1::Action& a, const std::string& field, Action* out) {
  std::vector<double> values(a.values().begin(), a.values().end());
  if (std::string e = action_error(values.data(), values.size()); !e.empty()) return field + ".values: " + e;
  std::copy(values.begin(), values.end(), out->begin());
  return {};
}

void action_to_proto(const Action& a, v1::Action* out) {
  out->clear_values();
  for (double v : a) out->add_values(static_cast<float>(v));
}

}  // namespace

std::string from_proto(const v1::PredictRequest& request, const InputLimits& limits, PolicyInput* out) {
  if (!request.has_image()) return "image: missing (the marked RGB frame the policy sees)";
  if (std::string e = rgb_from_proto(request.image(), limits, &out->rgb_marked); !e.empty()) return e;
  out->depth_m.release();
  if (request.has_depth())
    if (std::string e = depth_from_proto(request.depth(), out->rgb_marked.size(), &out->depth_m); !e.empty()) return e;
  if (request.instruction().empty() || only_whitespace(request.instruction()))
    return "instruction: empty (say what to do, e.g. \"Pick up the object by the green region and place it on the blue region.\")";
  if (request.instruction().size() > limits.max_instruction_bytes)
    return "instruction: " + std::to_string(request.instruction().size()) + " bytes, over the limit of " +
           std::to_string(limits.max_instruction_bytes);
  out->instruction = request.instruction();
  out->robot.reset();
  if (request.has_robot()) {
    RobotState robot;
    if (!request.robot().has_t_world_tcp()) return "robot.T_world_tcp: missing";
    if (std::string e = wire::from_proto(request.robot().t_world_tcp(), "robot.T_world_tcp", &robot.T_world_tcp); !e.empty()) return e;
    robot.gripper_opening = request.robot().gripper_opening();
    if (!std::isfinite(robot.gripper_opening))
      return "robot.gripper_opening: " + std::to_string(robot.gripper_opening) + " is not finite";
    for (int i = 0; i < request.robot().joint_positions_rad_size(); ++i) {
      const double q = request.robot().joint_positions_rad(i);
      if (!std::isfinite(q)) return "robot.joint_positions_rad[" + std::to_string(i) + "]: not finite";
      robot.joint_positions_rad.push_back(q);
    }
    out->robot = std::move(robot);
  }
  switch (request.stage()) {
    case v1::TASK_STAGE_UNSPECIFIED:
    case v1::PRE_GRASP: out->stage = TaskStage::kPreGrasp; break;
    case v1::POST_GRASP: out->stage = TaskStage::kPostGrasp; break;
    default:
      return "stage: " + wire::enum_text("", request.stage()) + " is not a TaskStage (PRE_GRASP or POST_GRASP)";
  }
  out->unnorm_key = request.unnorm_key();
  if (request.episode_id().size() > kMaxEpisodeIdBytes)
    return "episode_id: " + std::to_string(request.episode_id().size()) + " bytes, at most " +
           std::to_string(kMaxEpisodeIdBytes);
  if (request.step_index() > static_cast<std::uint32_t>(std::numeric_limits<int>::max()))
    return "step_index: " + std::to_string(request.step_index()) + " is too large";
  out->episode_id = request.episode_id();
  out->step_index = static_cast<int>(request.step_index());
  return {};
}

void to_proto(const PolicyInput& input, v1::PredictRequest* out) {
  v1::Image* image = out->mutable_image();
  image->set_width(static_cast<std::uint32_t>(input.rgb_marked.cols));
  image->set_height(static_cast<std::uint32_t>(input.rgb_marked.rows));
  image->set_encoding(v1::Image::RAW_RGB8);
  const cv::Mat3b rgb = input.rgb_marked.isContinuous() ? input.rgb_marked : input.rgb_marked.clone();
  image->set_data(reinterpret_cast<const char*>(rgb.data), rgb.total() * 3);
  out->clear_depth();
  if (!input.depth_m.empty()) {
    v1::Image* depth = out->mutable_depth();
    depth->set_width(static_cast<std::uint32_t>(input.depth_m.cols));
    depth->set_height(static_cast<std::uint32_t>(input.depth_m.rows));
    depth->set_encoding(v1::Image::RAW_DEPTH32F);
    const cv::Mat1f d = input.depth_m.isContinuous() ? input.depth_m : input.depth_m.clone();
    depth->set_data(reinterpret_cast<const char*>(d.data), d.total() * 4);
  }
  out->set_instruction(input.instruction);
  out->clear_robot();
  if (input.robot) {
    v1::RobotState* robot = out->mutable_robot();
    wire::to_proto(input.robot->T_world_tcp, robot->mutable_t_world_tcp());
    robot->set_gripper_opening(input.robot->gripper_opening);
    for (double q : input.robot->joint_positions_rad) robot->add_joint_positions_rad(q);
  }
  out->set_stage(input.stage == TaskStage::kPostGrasp ? v1::POST_GRASP : v1::PRE_GRASP);
  out->set_unnorm_key(input.unnorm_key);
  out->set_episode_id(input.episode_id);
  out->set_step_index(static_cast<std::uint32_t>(std::max(0, input.step_index)));
}

void to_proto(const PolicyOutput& output, v1::PredictResponse* out) {
  action_to_proto(output.action, out->mutable_action());
  out->set_inference_ms(output.inference_ms);
  out->clear_chunk();
  for (const Action& a : output.chunk) action_to_proto(a, out->add_chunk());
}

std::string from_proto(const v1::PredictResponse& response, PolicyOutput* out) {
  if (!response.has_action()) return "action: missing";
  if (std::string e = action_from_proto(response.action(), "action", &out->action); !e.empty()) return e;
  out->chunk.clear();
  for (int k = 0; k < response.chunk_size(); ++k) {
    Action a{};
    if (std::string e = action_from_proto(response.chunk(k), "chunk[" + std::to_string(k) + "]", &a); !e.empty()) return e;
    out->chunk.push_back(a);
  }
  if (!out->chunk.empty() && out->chunk.front() != out->action) return "chunk[0]: differs from action";
  out->inference_ms = response.inference_ms();
  if (!std::isfinite(out->inference_ms) || out->inference_ms < 0)
    return "inference_ms: " + std::to_string(out->inference_ms) + " is not a duration";
  return {};
}

grpc::StatusCode to_grpc_code(PolicyErrorCode code) {
  switch (code) {
    case PolicyErrorCode::kInvalidArgument: return grpc::StatusCode::INVALID_ARGUMENT;
    case PolicyErrorCode::kFailedPrecondition: return grpc::StatusCode::FAILED_PRECONDITION;
    case PolicyErrorCode::kDeadlineExceeded: return grpc::StatusCode::DEADLINE_EXCEEDED;
    case PolicyErrorCode::kUnavailable: return grpc::StatusCode::UNAVAILABLE;
    case PolicyErrorCode::kUnknown: return grpc::StatusCode::UNKNOWN;
    case PolicyErrorCode::kInternal: return grpc::StatusCode::INTERNAL;
  }
  return grpc::StatusCode::INTERNAL;
}

PolicyErrorCode from_grpc_code(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::OUT_OF_RANGE:
    case grpc::StatusCode::RESOURCE_EXHAUSTED: return PolicyErrorCode::kInvalidArgument;
    case grpc::StatusCode::FAILED_PRECONDITION: return PolicyErrorCode::kFailedPrecondition;
    case grpc::StatusCode::DEADLINE_EXCEEDED: return PolicyErrorCode::kDeadlineExceeded;
    case grpc::StatusCode::UNAVAILABLE: return PolicyErrorCode::kUnavailable;
    case grpc::StatusCode::UNKNOWN: return PolicyErrorCode::kUnknown;
    default: return PolicyErrorCode::kInternal;
  }
}

grpc::Status to_grpc_status(const PolicyError& error) { return grpc::Status(to_grpc_code(error.code()), error.what()); }

}  // namespace spacevla::policy
