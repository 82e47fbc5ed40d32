// T_world_stage from a config file and from three touched table points (Eigen's Umeyama).
#include <gtest/gtest.h>

#include <fstream>
#include <random>

#include "anchor_server/test_support.hpp"
#include "spacevla/xr_client/calibration.hpp"

namespace {

using namespace spacevla::xr_client;
using spacevla::anchor_server::testing::TempDir;

Eigen::Isometry3d some_T_world_stage() {
  Eigen::Isometry3d T = default_T_world_stage();
  T = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()) * T;  // the user stands turned 23 degrees
  T.translation() += Eigen::Vector3d(0.6, -1.1, 0.0);
  return T;
}

TEST(CalibrationTest, ThreeNoisyPointsRecoverTheTransform) {
  const Eigen::Isometry3d truth = some_T_world_stage();
  // Three table points 30-40 cm apart, touched with 2 mm (1 sigma per axis) of controller noise.
  const std::vector<Eigen::Vector3d> p_world{{0.35, -0.2, 0.0}, {0.35, 0.2, 0.0}, {0.05, 0.0, 0.0}};
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.002);
  double worst_position_error_m = 0.0, worst_angle_rad = 0.0, mean_rms = 0.0;
  const int trials = 200;
  for (int trial = 0; trial < trials; ++trial) {
    std::vector<Eigen::Vector3d> p_stage;
    for (const auto& w : p_world) p_stage.push_back(truth.inverse() * w + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
    const PointCalibration c = solve_point_calibration(p_stage, p_world);
    mean_rms += c.rms_residual_m / trials;
    // Error where it matters: at the mug on the table.
    const Eigen::Vector3d mug_stage = truth.inverse() * Eigen::Vector3d(0.1, 0.0, 0.05);
    worst_position_error_m = std::max(worst_position_error_m, (c.T_world_stage * mug_stage - truth * mug_stage).norm());
    worst_angle_rad = std::max(worst_angle_rad, Eigen::AngleAxisd(c.T_world_stage.linear().transpose() * truth.linear()).angle());
    EXPECT_LT(c.rms_residual_m, 0.006);
  }
  std::printf("[ calibration ] 3 points, 2 mm noise, %d trials: mean RMS residual %.2f mm, worst mug-position error "
              "%.2f mm, worst rotation error %.3f deg\n",
              trials, mean_rms * 1e3, worst_position_error_m * 1e3, worst_angle_rad * 180.0 / M_PI);
  EXPECT_LT(worst_position_error_m, 0.008);
  EXPECT_LT(worst_angle_rad, 0.03);
  // Noise-free points: exact.
  std::vector<Eigen::Vector3d> exact;
  for (const auto& w : p_world) exact.push_back(truth.inverse() * w);
  const PointCalibration c = solve_point_calibration(exact, p_world);
  EXPECT_LT(c.rms_residual_m, 1e-12);
  EXPECT_TRUE(c.T_world_stage.isApprox(truth, 1e-9));
}

TEST(CalibrationTest, DegenerateInputIsRefused) {
  const std::vector<Eigen::Vector3d> line{{0, 0, 0}, {0.1, 0, 0}, {0.2, 0, 0}};
  EXPECT_THROW(solve_point_calibration(line, line), CalibrationError);
  EXPECT_THROW(solve_point_calibration({{0, 0, 0}, {1, 0, 0}}, {{0, 0, 0}, {1, 0, 0}}), CalibrationError);
  EXPECT_THROW(solve_point_calibration({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 0, 0}, {1, 0, 0}}), CalibrationError);
}

TEST(CalibrationTest, ConfigFiles) {
  TempDir dir;
  const std::string explicit_file = dir.file("explicit.json");
  std::ofstream(explicit_file) << R"({"T_world_stage": {"translation": [0.1, 0.2, -0.75],
                                     "rotation": {"qw": 0.70710678, "qx": 0.70710678, "qy": 0, "qz": 0}}})";
  const Eigen::Isometry3d T = load_T_world_stage(explicit_file);
  EXPECT_TRUE(T.translation().isApprox(Eigen::Vector3d(0.1, 0.2, -0.75)));
  // 90 degrees about x: stage y (up) becomes world z (up).
  EXPECT_TRUE((T.linear() * Eigen::Vector3d::UnitY()).isApprox(Eigen::Vector3d::UnitZ(), 1e-6));

  const Eigen::Isometry3d truth = some_T_world_stage();
  const std::string points_file = dir.file("points.json");
  {
    std::ofstream out(points_file);
    out << "{\"points\": [";
    const std::vector<Eigen::Vector3d> w{{0.35, -0.2, 0.0}, {0.35, 0.2, 0.0}, {0.05, 0.0, 0.0}};
    for (size_t i = 0; i < w.size(); ++i) {
      const Eigen::Vector3d s = truth.inverse() * w[i];
      out << (i ? "," : "") << "{\"stage\": [" << s.x() << "," << s.y() << "," << s.z() << "], \"world\": [" << w[i].x()
          << "," << w[i].y() << "," << w[i].z() << "]}";
    }
    out << "]}";
  }
  PointCalibration solved;
  EXPECT_TRUE(load_T_world_stage(points_file, &solved).isApprox(truth, 1e-5));
  EXPECT_LT(solved.rms_residual_m, 1e-5);

  const std::string bad = dir.file("bad.json");
  std::ofstream(bad) << R"({"T_world_stage": {"translation": [0, 0, 0], "rotation": {"qw": 1, "qx": 0, "qy": 0}}})";
  try {
    load_T_world_stage(bad);
    ADD_FAILURE() << "accepted a rotation without qz";
  } catch (const CalibrationError& e) {
    EXPECT_NE(std::string(e.what()).find("T_world_stage.rotation.qz"), std::string::npos) << e.what();
  }
  EXPECT_THROW(load_T_world_stage(dir.file("absent.json")), CalibrationError);
}

TEST(CalibrationTest, DefaultMapsStageUpToWorldUp) {
  const Eigen::Isometry3d T = default_T_world_stage();
  EXPECT_TRUE((T.linear() * Eigen::Vector3d::UnitY()).isApprox(Eigen::Vector3d::UnitZ()));
  EXPECT_TRUE((T.linear() * -Eigen::Vector3d::UnitZ()).isApprox(Eigen::Vector3d::UnitY()));  // stage forward = world +y
  EXPECT_NEAR((T * Eigen::Vector3d::Zero()).z(), -0.75, 1e-12);  // the floor
  EXPECT_NEAR(T.linear().determinant(), 1.0, 1e-12);
}

}  // namespace
