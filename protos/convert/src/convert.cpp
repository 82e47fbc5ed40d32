#include "spacevla/wire/convert.hpp"

#include <sstream>

namespace spacevla::wire {

pj::Vector3d from_proto(const v1::Vec3& v) { return {v.x(), v.y(), v.z()}; }

void to_proto(const pj::Vector3d& v, v1::Vec3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

void to_proto(const pj::Isometry3d& T, v1::Pose* out) {
  to_proto(pj::Vector3d(T.translation()), out->mutable_translation());
  const pj::QuatWxyz q = pj::to_wxyz(pj::Quaterniond(T.linear()).normalized());
  v1::Quat* r = out->mutable_rotation();
  r->set_qw(q.qw);
  r->set_qx(q.qx);
  r->set_qy(q.qy);
  r->set_qz(q.qz);
}

void to_proto(const pj::Camera& camera, v1::CameraModel* out) {
  const pj::Intrinsics& K = camera.intrinsics;
  v1::Intrinsics* k = out->mutable_intrinsics();
  k->set_width(static_cast<uint32_t>(K.width));
  k->set_height(static_cast<uint32_t>(K.height));
  k->set_fx(K.fx);
  k->set_fy(K.fy);
  k->set_cx(K.cx);
  k->set_cy(K.cy);
  const pj::Distortion& d = camera.distortion;
  if (!d.is_zero()) {
    v1::Distortion* pd = out->mutable_distortion();
    pd->set_k1(d.k1);
    pd->set_k2(d.k2);
    pd->set_p1(d.p1);
    pd->set_p2(d.p2);
    pd->set_k3(d.k3);
  }
  to_proto(camera.T_world_cam, out->mutable_t_world_cam());
}

std::string from_proto(const v1::Vec3& v, const std::string& field, bool require_nonzero, pj::Vector3d* out) {
  *out = from_proto(v);
  if (std::string err = pj::check_finite(*out, field); !err.empty()) return err;
  if (require_nonzero && out->cwiseAbs().maxCoeff() == 0.0) return field + ": must have non-zero length";
  return {};
}

std::string direction_from_proto(const v1::Vec3& v, const std::string& field, pj::Vector3d* unit_out) {
  pj::Vector3d d;
  if (std::string err = from_proto(v, field, true, &d); !err.empty()) return err;
  *unit_out = (d / d.cwiseAbs().maxCoeff()).normalized();
  return {};
}

std::string quoted(const std::string& value, size_t max_chars) {
  if (value.size() <= max_chars) return "'" + value + "'";
  return "'" + value.substr(0, max_chars) + "...' (" + std::to_string(value.size()) + " bytes)";
}

std::string enum_text(const std::string& name, int value) { return name.empty() ? std::to_string(value) : name; }

std::string from_proto(const v1::Pose& pose, const std::string& field, pj::Isometry3d* out) {
  pj::Vector3d t;
  if (std::string err = from_proto(pose.translation(), field + ".translation", false, &t); !err.empty()) return err;
  pj::Quaterniond q = pj::Quaterniond::Identity();
  if (pose.has_rotation()) {
    const v1::Quat& r = pose.rotation();
    const pj::QuatWxyz wxyz{r.qw(), r.qx(), r.qy(), r.qz()};
    if (std::string err = pj::check_unit_quat(wxyz, field + ".rotation"); !err.empty()) return err;
    q = pj::to_eigen(wxyz);
  }
  *out = pj::make_pose(t, q);
  return {};
}

std::string from_proto(const v1::CameraModel& camera, const std::string& field, pj::Camera* out) {
  if (!camera.has_intrinsics()) return field + ".intrinsics: missing";
  if (!camera.has_t_world_cam()) return field + ".T_world_cam: missing";
  const v1::Intrinsics& k = camera.intrinsics();
  // Sizes travel as uint32, the camera model holds int: report an oversize value as it was sent.
  for (const auto& [value, name] : {std::pair{k.width(), "width"}, std::pair{k.height(), "height"}}) {
    if (value > static_cast<uint32_t>(pj::kMaxImageSide)) {
      return field + ".intrinsics." + name + ": " + std::to_string(value) + " must be in [1, " +
             std::to_string(pj::kMaxImageSide) + "]";
    }
  }
  out->intrinsics = pj::Intrinsics{static_cast<int>(k.width()), static_cast<int>(k.height()), k.fx(), k.fy(), k.cx(), k.cy()};
  const v1::Distortion& d = camera.distortion();
  out->distortion = pj::Distortion{d.k1(), d.k2(), d.p1(), d.p2(), d.k3()};
  if (std::string err = from_proto(camera.t_world_cam(), field + ".T_world_cam", &out->T_world_cam); !err.empty()) {
    return err;
  }
  return pj::check_camera(*out, field);
}

}  // namespace spacevla::wire
