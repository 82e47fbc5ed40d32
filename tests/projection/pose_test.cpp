// Poses: quaternion validation, the w-first convention, make_pose, frame_from_normal.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "spacevla/projection/pose.hpp"
#include "test_geometry.hpp"

namespace spacevla::projection {
namespace {

TEST(Pose, CheckUnitQuatAcceptsUnit) {
  EXPECT_EQ(check_unit_quat(QuatWxyz{}, "pose.rotation"), "");
  EXPECT_EQ(check_unit_quat(QuatWxyz{0, 0, 0, 1}, "pose.rotation"), "");
  EXPECT_EQ(check_unit_quat(QuatWxyz{0.5, -0.5, 0.5, -0.5}, "pose.rotation"), "");
  EXPECT_EQ(check_unit_quat(QuatWxyz{1.0 + 0.5 * kUnitQuatTolerance, 0, 0, 0}, "q"), "");  // within tolerance
  std::mt19937_64 rng(3);
  for (int i = 0; i < 100; ++i) {
    EXPECT_EQ(check_unit_quat(to_wxyz(testing::random_rotation(rng)), "q"), "");
  }
}

TEST(Pose, CheckUnitQuatRejectsNanAndNonUnit) {
  std::string msg = check_unit_quat(QuatWxyz{std::nan(""), 0, 0, 0}, "anchor.pose.rotation");
  EXPECT_FALSE(msg.empty());
  EXPECT_NE(msg.find("anchor.pose.rotation"), std::string::npos) << msg;

  msg = check_unit_quat(QuatWxyz{1, 0, std::numeric_limits<double>::infinity(), 0}, "r");
  EXPECT_FALSE(msg.empty());

  msg = check_unit_quat(QuatWxyz{1.3, 0, 0, 0}, "anchor.pose.rotation");
  EXPECT_FALSE(msg.empty());
  EXPECT_NE(msg.find("anchor.pose.rotation"), std::string::npos) << msg;
  EXPECT_NE(msg.find("1.3"), std::string::npos) << msg;  // names the offending norm

  // Norm 1.3 spread over all components, and the zero quaternion.
  const double c = 1.3 / 2.0;
  EXPECT_NE(check_unit_quat(QuatWxyz{c, c, c, c}, "q").find("1.3"), std::string::npos);
  EXPECT_FALSE(check_unit_quat(QuatWxyz{0, 0, 0, 0}, "q").empty());
  EXPECT_FALSE(check_unit_quat(QuatWxyz{1.0 + 3 * kUnitQuatTolerance, 0, 0, 0}, "q").empty());
}

TEST(Pose, CheckFinite) {
  EXPECT_EQ(check_finite(Vector3d(1, 2, 3), "p"), "");
  const std::string msg = check_finite(Vector3d(1, std::nan(""), 3), "anchor.pose.translation");
  EXPECT_NE(msg.find("anchor.pose.translation"), std::string::npos) << msg;
  EXPECT_FALSE(all_finite(Vector3d(0, 0, -std::numeric_limits<double>::infinity())));
  EXPECT_TRUE(all_finite(Vector3d(0, 0, 1e300)));
}

TEST(Pose, QuaternionIsWFirst) {
  // 90 degrees about z, written w-first.
  const double h = std::sqrt(0.5);
  const QuatWxyz q{h, 0, 0, h};
  const Eigen::Quaterniond e = to_eigen(q);
  EXPECT_LT((e * Vector3d::UnitX() - Vector3d::UnitY()).norm(), 1e-12);
  const QuatWxyz back = to_wxyz(e);
  EXPECT_DOUBLE_EQ(back.qw, h);
  EXPECT_DOUBLE_EQ(back.qx, 0);
  EXPECT_DOUBLE_EQ(back.qy, 0);
  EXPECT_DOUBLE_EQ(back.qz, h);
}

TEST(Pose, MakePoseRenormalises) {
  const Eigen::Quaterniond q(2.0, 0.0, 0.0, 2.0);  // 90 degrees about z, norm 2*sqrt(2)
  const Isometry3d T = make_pose(Vector3d(1, 2, 3), q);
  EXPECT_LT((T.linear().transpose() * T.linear() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_LT((T * Vector3d::UnitX() - Vector3d(1, 3, 3)).norm(), 1e-12);  // p_a = T_a_b * p_b
}

void expect_frame(const Vector3d& p, const Vector3d& n) {
  const Isometry3d T = frame_from_normal(p, n);
  const Eigen::Matrix3d R = T.linear();
  ASSERT_TRUE(R.allFinite()) << "n = " << n.transpose();
  EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-12) << "n = " << n.transpose();
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12) << "n = " << n.transpose();  // right-handed
  EXPECT_LT((R.col(0).cross(R.col(1)) - R.col(2)).norm(), 1e-12);
  EXPECT_LT((R.col(2) - n.normalized()).norm(), 1e-12) << "n = " << n.transpose();
  EXPECT_LT((T.translation() - p).norm(), 1e-15);
  // x is the world axis least aligned with n, projected onto the tangent plane.
  Eigen::Index least = 0;
  n.normalized().cwiseAbs().minCoeff(&least);
  EXPECT_GT(R.col(0)[least], 0.0);
  const Vector3d e = Vector3d::Unit(least);
  const Vector3d x_expect = (e - e.dot(n.normalized()) * n.normalized()).normalized();
  EXPECT_LT((R.col(0) - x_expect).norm(), 1e-12);
}

TEST(Pose, FrameFromNormalIsRightHandedOrthonormal) {
  for (const Vector3d& n : {Vector3d(1, 0, 0), Vector3d(-1, 0, 0), Vector3d(0, 1, 0), Vector3d(0, -1, 0),
                            Vector3d(0, 0, 1), Vector3d(0, 0, -1), Vector3d(0, 0, 5), Vector3d(1, 1, 0),
                            Vector3d(1, 1, 1), Vector3d(-1e-9, 0, 1), Vector3d(0.3, -0.3, 1e-12)}) {
    expect_frame(Vector3d(0.1, -0.2, 0.3), n);
  }
  std::mt19937_64 rng(21);
  for (int i = 0; i < 500; ++i) {
    const Vector3d n = testing::random_unit(rng) * testing::uniform(rng, 0.1, 10.0);  // need not be unit
    expect_frame(Vector3d(testing::uniform(rng, -1, 1), 0, 2), n);
  }
}

}  // namespace
}  // namespace spacevla::projection
