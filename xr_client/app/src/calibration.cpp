#include "spacevla/xr_client/calibration.hpp"

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>

namespace spacevla::xr_client {

Eigen::Isometry3d default_T_world_stage() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  // Columns: the stage axes expressed in the world.
  T.linear() << 1, 0, 0,   //
      0, 0, -1,            //
      0, 1, 0;
  T.translation() = Eigen::Vector3d(0.0, 0.0, -0.75);
  return T;
}

PointCalibration solve_point_calibration(const std::vector<Eigen::Vector3d>& p_stage,
                                         const std::vector<Eigen::Vector3d>& p_world) {
  if (p_stage.size() != p_world.size()) {
    throw CalibrationError("calibration: " + std::to_string(p_stage.size()) + " stage points but " +
                           std::to_string(p_world.size()) + " world points");
  }
  if (p_stage.size() < 3) {
    throw CalibrationError("calibration: needs at least 3 point pairs, got " + std::to_string(p_stage.size()));
  }
  const Eigen::Index n = static_cast<Eigen::Index>(p_stage.size());
  Eigen::Matrix3Xd src(3, n), dst(3, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    src.col(i) = p_stage[static_cast<size_t>(i)];
    dst.col(i) = p_world[static_cast<size_t>(i)];
  }
  // Collinear (or coincident) points leave the rotation about their line free: the second singular
  // value of the centred stage points measures the spread off the best line.
  const Eigen::Matrix3Xd centred = src.colwise() - src.rowwise().mean();
  const Eigen::JacobiSVD<Eigen::Matrix3Xd> svd(centred);
  const double spread_m = svd.singularValues()(1) / std::sqrt(static_cast<double>(n));
  if (spread_m < 0.01) {
    throw CalibrationError("calibration: the stage points are (nearly) collinear (spread " + std::to_string(spread_m) +
                           " m off their line, need >= 0.01 m): touch three points that form a triangle");
  }
  PointCalibration out;
  out.T_world_stage.matrix() = Eigen::umeyama(src, dst, /*with_scaling=*/false);
  double sum_sq = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double r = (out.T_world_stage * src.col(i) - dst.col(i)).norm();
    sum_sq += r * r;
    out.max_residual_m = std::max(out.max_residual_m, r);
  }
  out.rms_residual_m = std::sqrt(sum_sq / static_cast<double>(n));
  return out;
}

namespace {

Eigen::Vector3d vec3_field(const nlohmann::json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 3) throw CalibrationError(where + ": expected an array of 3 numbers");
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    if (!j[static_cast<size_t>(i)].is_number()) throw CalibrationError(where + "[" + std::to_string(i) + "]: not a number");
    v[i] = j[static_cast<size_t>(i)].get<double>();
  }
  return v;
}

}  // namespace

void write_T_world_stage(const std::string& path, const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q(T.rotation());
  const nlohmann::json j = {
      {"T_world_stage",
       {{"translation", {T.translation().x(), T.translation().y(), T.translation().z()}},
        {"rotation", {{"qw", q.w()}, {"qx", q.x()}, {"qy", q.y()}, {"qz", q.z()}}}}}};
  std::ofstream out(path, std::ios::trunc);
  out << j.dump(2) << "\n";
  if (!out) throw CalibrationError(path + ": cannot write the calibration file");
}

Eigen::Isometry3d load_T_world_stage(const std::string& path, PointCalibration* solved) {
  std::ifstream in(path);
  if (!in) throw CalibrationError(path + ": cannot open the calibration file");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    throw CalibrationError(path + ": not JSON: " + e.what());
  }
  if (j.contains("T_world_stage")) {
    const auto& t = j["T_world_stage"];
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = vec3_field(t.value("translation", nlohmann::json()), path + ": T_world_stage.translation");
    const auto& r = t.value("rotation", nlohmann::json());
    double q[4];
    const char* names[4] = {"qw", "qx", "qy", "qz"};
    for (int i = 0; i < 4; ++i) {
      if (!r.is_object() || !r.contains(names[i]) || !r[names[i]].is_number())
        throw CalibrationError(path + ": T_world_stage.rotation." + names[i] + ": missing or not a number");
      q[i] = r[names[i]].get<double>();
    }
    const Eigen::Quaterniond quat(q[0], q[1], q[2], q[3]);
    if (std::abs(quat.norm() - 1.0) > 1e-3)
      throw CalibrationError(path + ": T_world_stage.rotation: quaternion norm " + std::to_string(quat.norm()) +
                             " is not 1");
    T.linear() = quat.normalized().toRotationMatrix();
    return T;
  }
  if (j.contains("points")) {
    const auto& pts = j["points"];
    if (!pts.is_array()) throw CalibrationError(path + ": points: expected an array");
    std::vector<Eigen::Vector3d> stage, world;
    for (size_t i = 0; i < pts.size(); ++i) {
      const std::string where = path + ": points[" + std::to_string(i) + "]";
      stage.push_back(vec3_field(pts[i].value("stage", nlohmann::json()), where + ".stage"));
      world.push_back(vec3_field(pts[i].value("world", nlohmann::json()), where + ".world"));
    }
    try {
      const PointCalibration c = solve_point_calibration(stage, world);
      if (solved) *solved = c;
      return c.T_world_stage;
    } catch (const CalibrationError& e) {
      throw CalibrationError(path + ": " + e.what());
    }
  }
  throw CalibrationError(path + ": expected a 'T_world_stage' or a 'points' field");
}

}  // namespace spacevla::xr_client
