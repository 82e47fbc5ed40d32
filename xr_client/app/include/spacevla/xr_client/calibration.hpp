// Calibration between the headset's STAGE space and the robot world (docs/DESIGN.md conventions):
// T_world_stage maps points in STAGE coordinates (OpenXR: y up, origin on the floor) to the robot
// world (z up, origin on the robot base).
//
// Config file (JSON), either an explicit transform
//   {"T_world_stage": {"translation": [x, y, z], "rotation": {"qw": 1, "qx": 0, "qy": 0, "qz": 0}}}
// or a 3-point calibration: the user touched known table points with the controller
//   {"points": [{"stage": [x, y, z], "world": [x, y, z]}, ...]}   (at least 3, not collinear)
// solved as the least-squares rigid transform (Eigen::umeyama, no scale).
#pragma once

#include <Eigen/Geometry>

#include <stdexcept>
#include <string>
#include <vector>

namespace spacevla::xr_client {

class CalibrationError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The default when no calibration is given: stage axes turned into world axes (stage x -> world x,
// stage y (up) -> world z, stage z -> world -y) and the stage origin (the floor) 0.75 m below the
// world origin (a table-top robot base).
Eigen::Isometry3d default_T_world_stage();

struct PointCalibration {
  Eigen::Isometry3d T_world_stage = Eigen::Isometry3d::Identity();
  double rms_residual_m = 0.0;  // RMS of |T_world_stage * p_stage - p_world| over the points
  double max_residual_m = 0.0;
};

// Rigid least-squares fit of world = T * stage. Throws CalibrationError for fewer than 3 pairs, sizes
// that differ, or (near-)collinear points (the rotation about their line would be free).
PointCalibration solve_point_calibration(const std::vector<Eigen::Vector3d>& p_stage,
                                         const std::vector<Eigen::Vector3d>& p_world);

// Writes T in the explicit form above (throws CalibrationError when the file cannot be written).
void write_T_world_stage(const std::string& path, const Eigen::Isometry3d& T_world_stage);

// Reads a config file as described above; errors name the file and the bad field.
Eigen::Isometry3d load_T_world_stage(const std::string& path, PointCalibration* solved = nullptr);

}  // namespace spacevla::xr_client
