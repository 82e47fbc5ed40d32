// The simulated headset's input: a recorded trace of head and right-hand aim poses and buttons.
//
// Text format, one sample per line ('#' starts a comment, blank lines are skipped), 18 numbers:
//   t_s  head: px py pz qw qx qy qz  aim: px py pz qw qx qy qz  select undo tracked
// t_s is seconds since the session's first frame, strictly increasing. Poses are T_stage_head and
// T_stage_aim in the OpenXR STAGE space (metres, y up, origin on the floor); the aim pose's -z axis
// is the pointing ray (OpenXR's aim pose convention). select / undo are the two buttons (0 or 1),
// tracked is 0 when the controller has lost tracking (its location then carries no valid flags).
// Between samples a value holds until the next sample (buttons and poses alike).
#pragma once

#include <Eigen/Geometry>

#include <stdexcept>
#include <string>
#include <vector>

namespace spacevla::sim_headset {

struct TraceSample {
  double t_s = 0.0;
  Eigen::Isometry3d T_stage_head = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_stage_aim = Eigen::Isometry3d::Identity();
  bool select = false;
  bool undo = false;
  bool tracked = true;
};

// A parse error; what() is "<source>:<line>: <what was wrong>".
class TraceError : public std::runtime_error {
 public:
  TraceError(const std::string& source, int line, const std::string& message)
      : std::runtime_error(source + ":" + std::to_string(line) + ": " + message), line(line) {}
  int line;
};

class Trace {
 public:
  // Parses `text`; `source` names it in errors (a file name). Throws TraceError.
  static Trace parse(const std::string& text, const std::string& source);
  // Reads and parses a file; a missing file is a TraceError at line 0.
  static Trace load(const std::string& path);
  // The headset at rest: head 1.6 m above the stage origin, the controller held in front, no buttons,
  // no end.
  static Trace at_rest();

  // The sample in force at t_s (the last one at or before it; the first one before the trace starts).
  const TraceSample& at(double t_s) const;
  // Time of the last sample; the trace has ended once the display time passes it (never for at_rest).
  double end_s() const { return end_s_; }
  bool has_end() const { return has_end_; }
  const std::vector<TraceSample>& samples() const { return samples_; }

 private:
  std::vector<TraceSample> samples_;
  double end_s_ = 0.0;
  bool has_end_ = true;
};

// One line of the format, for tools that write traces (tests, the demo).
std::string format_trace_line(const TraceSample& s);

}  // namespace spacevla::sim_headset
