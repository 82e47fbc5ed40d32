#include "trace.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace spacevla::sim_headset {
namespace {

constexpr int kColumns = 18;
const char* const kColumnNames[kColumns] = {
    "t_s",    "head.px", "head.py", "head.pz", "head.qw", "head.qx", "head.qy", "head.qz", "aim.px",
    "aim.py", "aim.pz",  "aim.qw",  "aim.qx",  "aim.qy",  "aim.qz",  "select",  "undo",    "tracked"};

Eigen::Isometry3d pose_from(const double* v, const std::string& source, int line, const char* which) {
  Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);
  const double norm = q.norm();
  if (std::abs(norm - 1.0) > 1e-3) {
    throw TraceError(source, line,
                     std::string(which) + " quaternion (qw qx qy qz) has norm " + std::to_string(norm) +
                         ", expected 1 (within 1e-3)");
  }
  q.normalize();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.toRotationMatrix();
  T.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
  return T;
}

bool flag_from(double v, const std::string& source, int line, int column) {
  if (v != 0.0 && v != 1.0) {
    throw TraceError(source, line,
                     std::string(kColumnNames[column]) + " (column " + std::to_string(column + 1) + ") is " +
                         std::to_string(v) + ", expected 0 or 1");
  }
  return v == 1.0;
}

}  // namespace

Trace Trace::parse(const std::string& text, const std::string& source) {
  Trace trace;
  std::istringstream in(text);
  std::string raw;
  int line = 0;
  while (std::getline(in, raw)) {
    ++line;
    const std::string body = raw.substr(0, raw.find('#'));
    std::istringstream fields(body);
    std::vector<double> v;
    std::string token;
    while (fields >> token) {
      char* end = nullptr;
      const double x = std::strtod(token.c_str(), &end);
      if (end == token.c_str() || *end != '\0' || !std::isfinite(x)) {
        const int col = static_cast<int>(v.size());
        throw TraceError(source, line,
                         "'" + token + "' is not a finite number (column " + std::to_string(col + 1) +
                             (col < kColumns ? std::string(", ") + kColumnNames[col] : std::string()) + ")");
      }
      v.push_back(x);
    }
    if (v.empty()) continue;
    if (static_cast<int>(v.size()) != kColumns) {
      throw TraceError(source, line,
                       "expected 18 values (t_s, head px py pz qw qx qy qz, aim px py pz qw qx qy qz, select, undo, "
                       "tracked), got " + std::to_string(v.size()));
    }
    TraceSample s;
    s.t_s = v[0];
    if (s.t_s < 0.0) throw TraceError(source, line, "t_s is " + std::to_string(s.t_s) + ", expected >= 0");
    if (!trace.samples_.empty() && s.t_s <= trace.samples_.back().t_s) {
      throw TraceError(source, line,
                       "t_s " + std::to_string(s.t_s) + " does not increase (previous sample at " +
                           std::to_string(trace.samples_.back().t_s) + ")");
    }
    s.T_stage_head = pose_from(&v[1], source, line, "head");
    s.T_stage_aim = pose_from(&v[8], source, line, "aim");
    s.select = flag_from(v[15], source, line, 15);
    s.undo = flag_from(v[16], source, line, 16);
    s.tracked = flag_from(v[17], source, line, 17);
    trace.samples_.push_back(s);
  }
  if (trace.samples_.empty()) throw TraceError(source, line, "the trace has no samples");
  trace.end_s_ = trace.samples_.back().t_s;
  return trace;
}

Trace Trace::load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw TraceError(path, 0, "cannot open the trace file");
  std::ostringstream s;
  s << in.rdbuf();
  return parse(s.str(), path);
}

Trace Trace::at_rest() {
  Trace trace;
  TraceSample s;
  s.T_stage_head.translation() = Eigen::Vector3d(0.0, 1.6, 0.0);
  s.T_stage_aim.translation() = Eigen::Vector3d(0.2, 1.3, -0.3);
  trace.samples_.push_back(s);
  trace.has_end_ = false;
  return trace;
}

const TraceSample& Trace::at(double t_s) const {
  // First sample with t > t_s, then step back one (holding the previous value).
  auto it = std::upper_bound(samples_.begin(), samples_.end(), t_s,
                             [](double t, const TraceSample& s) { return t < s.t_s; });
  if (it == samples_.begin()) return samples_.front();
  return *(it - 1);
}

std::string format_trace_line(const TraceSample& s) {
  auto pose = [](const Eigen::Isometry3d& T) {
    const Eigen::Quaterniond q(T.rotation());
    char buf[256];
    std::snprintf(buf, sizeof buf, "%.9g %.9g %.9g %.12g %.12g %.12g %.12g", T.translation().x(), T.translation().y(),
                  T.translation().z(), q.w(), q.x(), q.y(), q.z());
    return std::string(buf);
  };
  char t[64];
  std::snprintf(t, sizeof t, "%.6f", s.t_s);
  return std::string(t) + "  " + pose(s.T_stage_head) + "  " + pose(s.T_stage_aim) + "  " + (s.select ? "1" : "0") +
         " " + (s.undo ? "1" : "0") + " " + (s.tracked ? "1" : "0");
}

}  // namespace spacevla::sim_headset
