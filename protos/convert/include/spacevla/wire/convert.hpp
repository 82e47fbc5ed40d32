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
// A direction: any finite vector of non-zero length (1e-300 and -1e300 alike), returned as a unit
// vector. Normalised after scaling by its largest component, so the squared norm can neither
// overflow nor underflow.
std::string direction_from_proto(const v1::Vec3& v, const std::string& field, pj::Vector3d* unit_out);

// For error messages that echo client input: 'value' in quotes, cut to `max_chars` with the full
// length noted ("'aaaa...' (10000 bytes)"), so a status never grows with what a client sent.
std::string quoted(const std::string& value, size_t max_chars = 64);
// An enum value for error messages: its name, or its number when it has no name ("99").
std::string enum_text(const std::string& name, int value);
// Finite translation; rotation absent = identity, present = unit within pj::kUnitQuatTolerance.
std::string from_proto(const v1::Pose& pose, const std::string& field, pj::Isometry3d* out);
// Positive finite intrinsics, finite distortion, valid pose; `field` is the CameraModel's path.
std::string from_proto(const v1::CameraModel& camera, const std::string& field, pj::Camera* out);

}  // namespace spacevla::wire
