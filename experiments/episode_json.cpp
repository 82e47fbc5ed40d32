#include "episode_json.hpp"

#include <array>
#include <stdexcept>

#include "spacevla/projection/pose.hpp"
#include "spacevla/wire/convert.hpp"

namespace spacevla::experiments {

namespace pj = spacevla::projection;
namespace sb = spacevla::sim_backend;
using nlohmann::json;

json pose_json(const Eigen::Isometry3d& T) {
  const pj::QuatWxyz q = pj::to_wxyz(Eigen::Quaterniond(T.linear()));
  const Eigen::Vector3d p = T.translation();
  return {{"p", {p.x(), p.y(), p.z()}}, {"q_wxyz", {q.qw, q.qx, q.qy, q.qz}}};
}

Eigen::Isometry3d pose_from_json(const json& j, const std::string& what) {
  try {
    const std::array<double, 3> p = j.at("p").get<std::array<double, 3>>();
    const std::array<double, 4> q = j.at("q_wxyz").get<std::array<double, 4>>();
    const pj::QuatWxyz quat{q[0], q[1], q[2], q[3]};
    const std::string error = pj::check_unit_quat(quat, "q_wxyz");
    if (!error.empty()) throw std::runtime_error(error);
    return pj::make_pose(Eigen::Vector3d(p[0], p[1], p[2]), pj::to_eigen(quat));
  } catch (const std::exception& e) {
    throw std::runtime_error(what + ": " + e.what());
  }
}

json camera_json(const pj::Camera& c) {
  const pj::Intrinsics& k = c.intrinsics;
  const pj::Distortion& d = c.distortion;
  return {{"T_world_cam", pose_json(c.T_world_cam)},
          {"intrinsics", {{"width", k.width}, {"height", k.height}, {"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy}}},
          {"distortion", {{"k1", d.k1}, {"k2", d.k2}, {"p1", d.p1}, {"p2", d.p2}, {"k3", d.k3}}}};
}

json events_json(const sb::TaskEvents& e) {
  return {{"grasped", e.grasped},   {"grasp_done", e.grasp_done}, {"grasp_success", e.grasp_success},
          {"released", e.released}, {"placed", e.placed},         {"place_success", e.place_success},
          {"dropped", e.dropped},   {"timed_out", e.timed_out},   {"done", e.done},
          {"grasp_distance_m", e.grasp_distance_m},               {"place_distance_m", e.place_distance_m}};
}

json anchor_json(const v1::Anchor& a) {
  pj::Isometry3d T_parent_anchor = pj::Isometry3d::Identity();
  const std::string error = wire::from_proto(a.t_parent_anchor(), "anchor.T_parent_anchor", &T_parent_anchor);
  if (!error.empty()) throw std::runtime_error("anchor " + a.anchor_id() + " from the server: " + error);
  return {{"anchor_id", a.anchor_id()},
          {"kind", v1::AnchorKind_Name(a.kind())},
          {"parent_object_id", a.parent_object_id()},
          {"T_parent_anchor", pose_json(T_parent_anchor)},
          {"radius_m", a.radius_m()},
          {"p_world_initial", {a.p_world().x(), a.p_world().y(), a.p_world().z()}}};
}

json mask_json(const v1::AnchorMask& m) {
  if (!m.png().empty() || !m.hidden_png().empty()) {
    throw std::runtime_error("mask of anchor " + m.anchor_id() + ": expected RLE masks (RenderMasks mask_encoding RLE)");
  }
  return {{"kind", v1::AnchorKind_Name(m.kind())},
          {"centre_px", {m.centre_u(), m.centre_v()}},
          {"centre_in_front", m.centre_in_front()},
          {"occluded", m.occluded()},
          {"visible_fraction", m.visible_fraction()},
          {"pixel_count", m.pixel_count()},
          {"bbox", {m.bbox().x(), m.bbox().y(), m.bbox().width(), m.bbox().height()}},
          {"rle", json(std::vector<uint32_t>(m.rle_runs().begin(), m.rle_runs().end()))},
          {"hidden_pixel_count", m.hidden_pixel_count()},
          {"hidden_bbox", {m.hidden_bbox().x(), m.hidden_bbox().y(), m.hidden_bbox().width(), m.hidden_bbox().height()}},
          {"hidden_rle", json(std::vector<uint32_t>(m.hidden_rle_runs().begin(), m.hidden_rle_runs().end()))}};
}

}  // namespace spacevla::experiments
