// Conversions between the wire types (spacevla.v1 protos) and the projection library's types, with
// validation. The only place proto quaternion fields are read or written.
//
// Every from_proto function returns an empty string on success, or a message that starts with the
// caller's field path (e.g. "camera.T_world_cam.rotation: quaternion norm 0 is not 1").
#pragma once

#include <string>

#include "spacevla/projection/camera.hpp"
#include "spacevla/projection/pose.hpp"
#include "spacevla/v1/common.pb.h"

namespace spacevla::wire {

namespace pj = spacevla::projection;

pj::Vector3d from_proto(const v1::Vec3& v);
void to_proto(const pj::Vector3d& v, v1::Vec3* out);
void to_proto(const pj::Isometry3d& T, v1::Pose* out);
void to_proto(const pj::Camera& camera, v1::CameraModel* out);

// Finite, non-zero-length (when require_nonzero) vector.
std::string from_proto(const v1::Vec3& v, const std::string& field, bool require_nonzero, pj::Vector3d* out);
// Finite translation; rotation absent = identity, present = unit within pj::kUnitQuatTolerance.
std::string from_proto(const v1::Pose& pose, const std::string& field, pj::Isometry3d* out);
// Positive finite intrinsics, finite distortion, valid pose; `field` is the CameraModel's path.
std::string from_proto(const v1::CameraModel& camera, const std::string& field, pj::Camera* out);

}  // namespace spacevla::wire
