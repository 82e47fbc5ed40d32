// Camera model: agreement with cv::projectPoints, undistortion round trips, the MuJoCo conversion,
// fovy intrinsics, look_at and check_camera.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <random>

#include "spacevla/projection/camera.hpp"
#include "test_geometry.hpp"

namespace spacevla::projection {
namespace {

using testing::pinhole;
using testing::random_pose;
using testing::random_rotation;
using testing::uniform;

Distortion random_distortion(std::mt19937_64& rng, double scale = 1.0) {
  Distortion d;
  d.k1 = scale * uniform(rng, -0.3, 0.3);
  d.k2 = scale * uniform(rng, -0.1, 0.1);
  d.p1 = scale * uniform(rng, -0.01, 0.01);
  d.p2 = scale * uniform(rng, -0.01, 0.01);
  d.k3 = scale * uniform(rng, -0.05, 0.05);
  return d;
}

Camera random_camera(std::mt19937_64& rng, double min_f_over_w, double max_f_over_w, double distortion_scale) {
  Camera cam;
  Intrinsics& K = cam.intrinsics;
  K.width = static_cast<int>(uniform(rng, 160, 1280));
  K.height = static_cast<int>(K.width * uniform(rng, 0.5, 1.0));
  K.fx = K.width * uniform(rng, min_f_over_w, max_f_over_w);
  K.fy = K.fx * uniform(rng, 0.95, 1.05);
  K.cx = 0.5 * K.width + uniform(rng, -0.05, 0.05) * K.width;
  K.cy = 0.5 * K.height + uniform(rng, -0.05, 0.05) * K.height;
  cam.distortion = random_distortion(rng, distortion_scale);
  cam.T_world_cam = random_pose(rng, 2.0);
  return cam;
}

TEST(Camera, ProjectMatchesOpenCVProjectPoints) {
  std::mt19937_64 rng(1234);
  int cameras = 0;
  double worst = 0;
  for (int c = 0; c < 250; ++c) {
    const Camera cam = random_camera(rng, 0.5, 1.5, 1.0);
    // Points in front, spread over (and a little beyond) the field of view.
    std::vector<cv::Point3d> pts_world;
    std::vector<Vector3d> pts;
    for (int i = 0; i < 40; ++i) {
      const double z = uniform(rng, 0.2, 6.0);
      const double x = uniform(rng, -0.6, 0.6) * cam.intrinsics.width / cam.intrinsics.fx * z;
      const double y = uniform(rng, -0.6, 0.6) * cam.intrinsics.height / cam.intrinsics.fy * z;
      const Vector3d p_world = cam.T_world_cam * Vector3d(x, y, z);
      pts.push_back(p_world);
      pts_world.emplace_back(p_world.x(), p_world.y(), p_world.z());
    }
    const Isometry3d T_cam_world = cam.T_world_cam.inverse();
    cv::Mat R_cv(3, 3, CV_64F);
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) R_cv.at<double>(r, k) = T_cam_world.linear()(r, k);
    cv::Mat rvec;
    cv::Rodrigues(R_cv, rvec);
    const cv::Mat tvec = (cv::Mat_<double>(3, 1) << T_cam_world.translation().x(), T_cam_world.translation().y(),
                          T_cam_world.translation().z());
    const cv::Mat K = (cv::Mat_<double>(3, 3) << cam.intrinsics.fx, 0, cam.intrinsics.cx, 0, cam.intrinsics.fy,
                       cam.intrinsics.cy, 0, 0, 1);
    const cv::Mat dist = (cv::Mat_<double>(1, 5) << cam.distortion.k1, cam.distortion.k2, cam.distortion.p1,
                          cam.distortion.p2, cam.distortion.k3);
    std::vector<cv::Point2d> uv_cv;
    cv::projectPoints(pts_world, rvec, tvec, K, dist, uv_cv);
    for (size_t i = 0; i < pts.size(); ++i) {
      Vector2d uv;
      ASSERT_TRUE(cam.project_world(pts[i], &uv));
      const double err = (uv - Vector2d(uv_cv[i].x, uv_cv[i].y)).norm();
      worst = std::max(worst, err);
      ASSERT_LT(err, 1e-6) << "camera " << c << " point " << i << ": ours (" << uv.transpose() << ") opencv ("
                           << uv_cv[i].x << ", " << uv_cv[i].y << ")";
    }
    ++cameras;
  }
  EXPECT_GE(cameras, 200);
  RecordProperty("worst_px", std::to_string(worst));
}

TEST(Camera, ProjectRejectsPointsNotInFront) {
  const Camera cam = pinhole(64, 48, 50);
  Vector2d uv(-7, -7);
  EXPECT_FALSE(cam.project_cam(Vector3d(0.1, 0.2, 0.0), &uv));
  EXPECT_FALSE(cam.project_cam(Vector3d(0.1, 0.2, -1.0), &uv));
  EXPECT_EQ(uv, Vector2d(-7, -7));  // untouched
  EXPECT_TRUE(cam.project_cam(Vector3d(0.0, 0.0, 1.0), &uv));
  EXPECT_NEAR(uv.x(), 31.5, 1e-12);
  EXPECT_NEAR(uv.y(), 23.5, 1e-12);
}

// Distortion and intrinsics for which the distortion is invertible over the whole image.
TEST(Camera, UnprojectRoundTripAcrossTheImage) {
  std::mt19937_64 rng(99);
  double worst = 0;
  for (int c = 0; c < 60; ++c) {
    // Half the cameras: full-strength distortion with a moderate field of view; the other half: wide
    // field of view with milder distortion.
    const bool wide = c % 2 == 1;
    const Camera cam = wide ? random_camera(rng, 0.9, 1.2, 0.2) : random_camera(rng, 1.6, 2.4, 1.0);
    const int W = cam.intrinsics.width, H = cam.intrinsics.height;
    const int step = std::max(1, W / 40);
    std::vector<Vector2d> samples;
    for (int v = 0; v < H; v += step)
      for (int u = 0; u < W; u += step) samples.emplace_back(u + 0.25, v + 0.75);
    for (double u : {0.0, W - 1.0})
      for (double v : {0.0, H - 1.0}) samples.emplace_back(u, v);  // corners
    for (const Vector2d& uv : samples) {
      const Vector2d xy = cam.normalized_from_pixel(uv);
      const Vector2d back = cam.pixel_from_normalized(xy);
      const double err = (back - uv).norm();
      worst = std::max(worst, err);
      ASSERT_LT(err, 1e-6) << "camera " << c << " pixel " << uv.transpose();
      // ray_cam is the unit ray through the same normalised point, and projects back to uv.
      const Vector3d ray = cam.ray_cam(uv);
      ASSERT_NEAR(ray.norm(), 1.0, 1e-12);
      ASSERT_GT(ray.z(), 0.0);
      Vector2d uv2;
      ASSERT_TRUE(cam.project_cam(2.5 * ray, &uv2));
      ASSERT_LT((uv2 - uv).norm(), 1e-6);
      // ray_world is the same ray rotated into the world.
      const Vector3d rw = cam.ray_world(uv);
      ASSERT_LT((rw - cam.T_world_cam.linear() * ray).norm(), 1e-12);
      Vector2d uv3;
      ASSERT_TRUE(cam.project_world(cam.T_world_cam.translation() + 1.7 * rw, &uv3));
      ASSERT_LT((uv3 - uv).norm(), 1e-6);
    }
  }
  RecordProperty("worst_px", std::to_string(worst));
}

TEST(Camera, UndistortedRayIsThePinholeRay) {
  Camera cam = pinhole(320, 240, 200);
  cam.intrinsics.fy = 210;
  cam.intrinsics.cx = 150;
  cam.intrinsics.cy = 130;
  const Vector3d r = cam.ray_cam(Vector2d(250, 30));
  const Vector3d expect = Vector3d((250 - 150) / 200.0, (30 - 130) / 210.0, 1.0).normalized();
  EXPECT_LT((r - expect).norm(), 1e-15);
}

TEST(Camera, RayTableMatchesRayCamAndRebuildsOnChange) {
  std::mt19937_64 rng(5);
  Camera cam = pinhole(48, 36, 40);
  cam.distortion = random_distortion(rng, 0.5);
  RayTable table;
  const auto& dirs = *table.directions_for(cam);
  ASSERT_EQ(dirs.size(), 48u * 36u);
  for (int v = 0; v < 36; ++v)
    for (int u = 0; u < 48; ++u)
      ASSERT_LT((dirs[v * 48 + u].cast<double>() - cam.ray_cam(Vector2d(u, v))).norm(), 1e-6);
  // Same camera (even with a new pose): no change.
  cam.T_world_cam = random_pose(rng, 1.0);
  const Eigen::Vector3f corner = (*table.directions_for(cam))[0];
  EXPECT_EQ(corner, dirs[0]);
  // New distortion: the table follows.
  cam.distortion.k1 += 0.2;
  const auto& dirs2 = *table.directions_for(cam);
  EXPECT_LT((dirs2[0].cast<double>() - cam.ray_cam(Vector2d(0, 0))).norm(), 1e-6);
  EXPECT_GT((dirs2[0] - corner).norm(), 1e-4f);
  // New size: the table follows.
  cam.intrinsics.width = 20;
  cam.intrinsics.height = 10;
  EXPECT_EQ(table.directions_for(cam)->size(), 200u);
}

TEST(Camera, RayTableRebuildCanBeCancelledAndLeavesNothingHalfBuilt) {
  std::mt19937_64 rng(6);
  Camera cam = pinhole(48, 36, 40);
  cam.distortion = random_distortion(rng, 0.5);
  RayTable table;
  int polls = 0;
  EXPECT_EQ(table.directions_for(cam, [&] { return ++polls > 3; }), nullptr);
  EXPECT_EQ(polls, 4) << "polled once per row until the answer was yes";
  // The next call builds the whole table again.
  const std::vector<Eigen::Vector3f>* dirs = table.directions_for(cam);
  ASSERT_NE(dirs, nullptr);
  ASSERT_EQ(dirs->size(), 48u * 36u);
  EXPECT_LT(((*dirs)[35 * 48 + 47].cast<double>() - cam.ray_cam(Vector2d(47, 35))).norm(), 1e-6);
}

// ---- MuJoCo convention -------------------------------------------------------------------------------

TEST(CameraMujoco, ConversionRoundTrips) {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 100; ++i) {
    const Isometry3d T_world_mj = random_pose(rng, 3.0);
    const Isometry3d T_world_cam = T_world_cam_from_mujoco(T_world_mj);
    EXPECT_TRUE(T_world_mjcam_from_optical(T_world_cam).isApprox(T_world_mj, 1e-12));
    EXPECT_TRUE(T_world_cam_from_mujoco(T_world_mjcam_from_optical(T_world_mj)).isApprox(T_world_mj, 1e-12));
    // Same position; a proper rotation.
    EXPECT_LT((T_world_cam.translation() - T_world_mj.translation()).norm(), 1e-15);
    EXPECT_NEAR(T_world_cam.linear().determinant(), 1.0, 1e-12);
    // x_opt = x_mj, y_opt = -y_mj, z_opt = -z_mj.
    EXPECT_LT((T_world_cam.linear().col(0) - T_world_mj.linear().col(0)).norm(), 1e-12);
    EXPECT_LT((T_world_cam.linear().col(1) + T_world_mj.linear().col(1)).norm(), 1e-12);
    EXPECT_LT((T_world_cam.linear().col(2) + T_world_mj.linear().col(2)).norm(), 1e-12);
  }
}

TEST(CameraMujoco, LooksDownMinusZWithYUp) {
  std::mt19937_64 rng(8);
  for (int i = 0; i < 50; ++i) {
    const Isometry3d T_world_mj = random_pose(rng, 2.0);
    Camera cam;
    cam.intrinsics = intrinsics_from_mujoco_fovy(640, 480, 45.0);
    cam.T_world_cam = T_world_cam_from_mujoco(T_world_mj);
    Vector2d uv;
    // On the MuJoCo camera's -z axis: the principal point.
    ASSERT_TRUE(cam.project_world(T_world_mj * Vector3d(0, 0, -1.3), &uv));
    EXPECT_NEAR(uv.x(), cam.intrinsics.cx, 1e-9);
    EXPECT_NEAR(uv.y(), cam.intrinsics.cy, 1e-9);
    // Along +y (up) of the MuJoCo camera: above the centre (smaller v), same column.
    ASSERT_TRUE(cam.project_world(T_world_mj * Vector3d(0, 0.2, -1.3), &uv));
    EXPECT_LT(uv.y(), cam.intrinsics.cy - 10);
    EXPECT_NEAR(uv.x(), cam.intrinsics.cx, 1e-9);
    // Along +x (right): right of the centre.
    ASSERT_TRUE(cam.project_world(T_world_mj * Vector3d(0.2, 0, -1.3), &uv));
    EXPECT_GT(uv.x(), cam.intrinsics.cx + 10);
    EXPECT_NEAR(uv.y(), cam.intrinsics.cy, 1e-9);
    // Behind a MuJoCo camera (+z): not in front.
    EXPECT_FALSE(cam.project_world(T_world_mj * Vector3d(0, 0, 1.0), &uv));
  }
}

TEST(CameraMujoco, FovyIntrinsicsPutTheFovEdgeOnTheImageEdge) {
  for (double fovy : {30.0, 45.0, 60.0, 90.0}) {
    for (auto [W, H] : {std::pair{640, 480}, std::pair{224, 224}, std::pair{320, 180}}) {
      Camera cam;
      cam.intrinsics = intrinsics_from_mujoco_fovy(W, H, fovy);
      EXPECT_EQ(cam.intrinsics.width, W);
      EXPECT_EQ(cam.intrinsics.height, H);
      EXPECT_DOUBLE_EQ(cam.intrinsics.fx, cam.intrinsics.fy);
      const double half = 0.5 * fovy * M_PI / 180.0;
      Vector2d uv;
      // Top edge of the vertical field of view: v = -0.5 (the top border of pixel row 0).
      ASSERT_TRUE(cam.project_cam(Vector3d(0, -std::tan(half), 1.0), &uv));
      EXPECT_NEAR(uv.y(), -0.5, 1e-9) << "fovy " << fovy << " " << W << "x" << H;
      EXPECT_NEAR(uv.x(), 0.5 * W - 0.5, 1e-9);
      // Bottom edge: v = H - 0.5.
      ASSERT_TRUE(cam.project_cam(Vector3d(0, std::tan(half), 1.0), &uv));
      EXPECT_NEAR(uv.y(), H - 0.5, 1e-9);
      // Square pixels: the horizontal edge at tan(fovx/2) = W/H tan(fovy/2) lands on u = W - 0.5.
      ASSERT_TRUE(cam.project_cam(Vector3d(std::tan(half) * W / H, 0, 1.0), &uv));
      EXPECT_NEAR(uv.x(), W - 0.5, 1e-9);
    }
  }
}

TEST(Camera, LookAtPointsZAtTheTarget) {
  std::mt19937_64 rng(11);
  for (int i = 0; i < 200; ++i) {
    const Vector3d eye(uniform(rng, -2, 2), uniform(rng, -2, 2), uniform(rng, -2, 2));
    Vector3d target(uniform(rng, -2, 2), uniform(rng, -2, 2), uniform(rng, -2, 2));
    if (i % 10 == 0) target = eye - Vector3d(0, 0, 1.5);  // straight down: up is parallel to forward
    if (i % 10 == 1) target = eye + Vector3d(0, 0, 0.7);  // straight up
    if ((target - eye).norm() < 0.1) continue;
    const Isometry3d T = look_at(eye, target);
    const Eigen::Matrix3d R = T.linear();
    ASSERT_TRUE(R.allFinite());
    EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
    EXPECT_LT((T.translation() - eye).norm(), 1e-15);
    EXPECT_LT((R.col(2) - (target - eye).normalized()).norm(), 1e-12);
    // The target projects to the principal point.
    Camera cam = pinhole(100, 80, 90, T);
    Vector2d uv;
    ASSERT_TRUE(cam.project_world(target, &uv));
    EXPECT_NEAR(uv.x(), cam.intrinsics.cx, 1e-9);
    EXPECT_NEAR(uv.y(), cam.intrinsics.cy, 1e-9);
    // When forward is not vertical, world up appears as image up: the camera's y axis points down.
    const Vector3d fwd = (target - eye).normalized();
    if (std::abs(fwd.z()) < 0.95) {
      EXPECT_LT(R.col(1).z(), 0.0);
      EXPECT_NEAR(R.col(0).z(), 0.0, 1e-12);  // no roll: image x stays horizontal
      ASSERT_TRUE(cam.project_world(target + Vector3d(0, 0, 0.1), &uv));
      EXPECT_LT(uv.y(), cam.intrinsics.cy);
    }
  }
}

TEST(Camera, CheckCameraNamesTheBadField) {
  Camera good = pinhole(640, 480, 500, look_at(Vector3d(1, 1, 1), Vector3d::Zero()));
  good.distortion.k1 = 0.1;
  EXPECT_EQ(check_camera(good, "camera"), "");

  Camera c = good;
  c.intrinsics.width = 0;
  std::string msg = check_camera(c, "camera");
  EXPECT_NE(msg.find("camera.intrinsics.width"), std::string::npos) << msg;

  c = good;
  c.intrinsics.height = -4;
  msg = check_camera(c, "cam");
  EXPECT_NE(msg.find("cam.intrinsics.height"), std::string::npos) << msg;

  c = good;
  c.intrinsics.fx = std::nan("");
  msg = check_camera(c, "camera");
  EXPECT_NE(msg.find("camera.intrinsics.fx"), std::string::npos) << msg;

  c = good;
  c.intrinsics.fx = -3;
  msg = check_camera(c, "camera");
  EXPECT_NE(msg.find("camera.intrinsics.fx"), std::string::npos) << msg;
  EXPECT_NE(msg.find("-3"), std::string::npos) << msg;

  c = good;
  c.intrinsics.fy = 0;
  msg = check_camera(c, "camera");
  EXPECT_NE(msg.find("camera.intrinsics.fy"), std::string::npos) << msg;

  c = good;
  c.intrinsics.cy = std::numeric_limits<double>::infinity();
  EXPECT_NE(check_camera(c, "camera").find("camera.intrinsics"), std::string::npos);

  c = good;
  c.distortion.k2 = std::nan("");
  EXPECT_NE(check_camera(c, "camera").find("camera.distortion"), std::string::npos);

  c = good;
  c.T_world_cam.translation().y() = std::nan("");
  msg = check_camera(c, "camera");
  EXPECT_NE(msg.find("camera.T_world_cam"), std::string::npos) << msg;

  c = good;
  c.T_world_cam.linear()(1, 2) = std::numeric_limits<double>::infinity();
  msg = check_camera(c, "camera");
  EXPECT_NE(msg.find("camera.T_world_cam"), std::string::npos) << msg;
}

}  // namespace
}  // namespace spacevla::projection
