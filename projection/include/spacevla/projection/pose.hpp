// Poses and the one place for the quaternion convention.
//
// A transform named T_a_b maps points in frame b to frame a: p_a = T_a_b * p_b (Eigen::Isometry3d).
// Quaternions are Hamilton, stored and transmitted w-first as (qw, qx, qy, qz), the MuJoCo order.
// Eigen's Quaterniond constructor also takes (w, x, y, z), but its coeffs() are (x, y, z, w): never
// read or write quaternions positionally outside this header.
#pragma once

#include <Eigen/Geometry>
#include <string>

namespace spacevla::projection {

using Eigen::Isometry3d;
using Eigen::Quaterniond;
using Eigen::Vector2d;
using Eigen::Vector3d;

// Tolerance on |q| - 1 above which a quaternion is rejected rather than renormalised.
inline constexpr double kUnitQuatTolerance = 1e-3;

struct QuatWxyz {
  double qw = 1, qx = 0, qy = 0, qz = 0;
};

inline Quaterniond to_eigen(const QuatWxyz& q) { return Quaterniond(q.qw, q.qx, q.qy, q.qz); }
inline QuatWxyz to_wxyz(const Quaterniond& q) { return {q.w(), q.x(), q.y(), q.z()}; }

bool all_finite(const Vector3d& v);

// Empty when q is a finite quaternion within kUnitQuatTolerance of unit norm; otherwise a message
// that names `field` and the offending value, e.g. "pose.rotation: norm 1.3 is not 1".
std::string check_unit_quat(const QuatWxyz& q, const std::string& field);
// Empty when v is finite; otherwise a message naming `field`.
std::string check_finite(const Vector3d& v, const std::string& field);

// Rigid transform from a translation and a (renormalised) rotation.
Isometry3d make_pose(const Vector3d& translation, const Quaterniond& rotation);

// A frame at `p` whose +z axis is the unit normal `n`; x and y complete a right-handed frame in a
// deterministic way (x is the world axis least aligned with n, projected onto the tangent plane).
Isometry3d frame_from_normal(const Vector3d& p, const Vector3d& n);

}  // namespace spacevla::projection
