// spacevla.v1.PredictRequest / PredictResponse <-> PolicyInput / PolicyOutput, with validation. Every
// from_proto returns an empty string on success or a message that starts with the field path
// ("image.data: 1000 bytes, expected 224 x 224 x 3 = 150528 for RAW_RGB8"), like protos/convert.
#pragma once

#include <grpcpp/support/status.h>

#include <cstdint>
#include <string>

#include "spacevla/policy/policy.hpp"
#include "spacevla/v1/policy.pb.h"

namespace spacevla::policy {

struct InputLimits {
  std::uint64_t max_image_pixels = 4u << 20;  // width x height (docs/DESIGN.md §5, bounded work)
  std::size_t max_instruction_bytes = 4096;
};

// image: RAW_RGB8 or PNG (the header's size must match width x height, checked before decoding);
// depth: absent, or RAW_DEPTH32F of the image's size with values >= 0 or +inf; instruction non-empty
// and not only whitespace; robot: absent, or a valid pose (unit quaternion) and a finite gripper
// opening; stage: UNSPECIFIED, PRE_GRASP or POST_GRASP. The unnorm_key is copied, not judged here.
std::string from_proto(const v1::PredictRequest& request, const InputLimits& limits, PolicyInput* out);
// The image travels as RAW_RGB8, depth as RAW_DEPTH32F.
void to_proto(const PolicyInput& input, v1::PredictRequest* out);

void to_proto(const PolicyOutput& output, v1::PredictResponse* out);
// A reply from a remote PolicyService: 7 values, finite, in the envelope, chunk[0] == action.
std::string from_proto(const v1::PredictResponse& response, PolicyOutput* out);

grpc::StatusCode to_grpc_code(PolicyErrorCode code);
PolicyErrorCode from_grpc_code(grpc::StatusCode code);
grpc::Status to_grpc_status(const PolicyError& error);

}  // namespace spacevla::policy
