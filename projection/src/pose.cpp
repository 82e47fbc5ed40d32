#include "spacevla/projection/pose.hpp"

#include <cmath>
#include <sstream>

namespace spacevla::projection {

bool all_finite(const Vector3d& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }

std::string check_unit_quat(const QuatWxyz& q, const std::string& field) {
  if (!(std::isfinite(q.qw) && std::isfinite(q.qx) && std::isfinite(q.qy) && std::isfinite(q.qz))) {
    return field + ": quaternion has a non-finite component (expected finite qw qx qy qz)";
  }
  const double norm = std::sqrt(q.qw * q.qw + q.qx * q.qx + q.qy * q.qy + q.qz * q.qz);
  if (std::abs(norm - 1.0) > kUnitQuatTolerance) {
    std::ostringstream msg;
    msg << field << ": quaternion norm " << norm << " is not 1 (tolerance " << kUnitQuatTolerance
        << "; the identity is qw=1)";
    return msg.str();
  }
  return {};
}

std::string check_finite(const Vector3d& v, const std::string& field) {
  if (all_finite(v)) return {};
  std::ostringstream msg;
  msg << field << ": (" << v.x() << ", " << v.y() << ", " << v.z() << ") is not finite";
  return msg.str();
}

Isometry3d make_pose(const Vector3d& translation, const Quaterniond& rotation) {
  Isometry3d T = Isometry3d::Identity();
  T.linear() = rotation.normalized().toRotationMatrix();
  T.translation() = translation;
  return T;
}

Isometry3d frame_from_normal(const Vector3d& p, const Vector3d& n) {
  const Vector3d z = n.normalized();
  Eigen::Index least = 0;
  z.cwiseAbs().minCoeff(&least);
  Vector3d x = Vector3d::Unit(least);
  x = (x - x.dot(z) * z).normalized();
  Isometry3d T = Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = z.cross(x);
  T.linear().col(2) = z;
  T.translation() = p;
  return T;
}

}  // namespace spacevla::projection
