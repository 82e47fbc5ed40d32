// Helpers of the XR client tests: child processes (the real anchor_server, the spacevla_xr binary),
// environment switches for the loader / validation layer / simulated headset, and trace writing.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Geometry>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "trace.hpp"

extern char** environ;

namespace spacevla::xr_client::testing {

// A child process with stdout and stderr on pipes; killed (SIGKILL) on destruction if still running.
class Child {
 public:
  Child(const std::string& binary, const std::vector<std::string>& args, const std::map<std::string, std::string>& env = {},
        const std::vector<std::string>& unset = {}) {
    int out[2], err[2];
    if (::pipe2(out, O_CLOEXEC) != 0 || ::pipe2(err, O_CLOEXEC) != 0) throw std::runtime_error("pipe");
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, out[1], 1);
    posix_spawn_file_actions_adddup2(&actions, err[1], 2);
    std::vector<std::string> argv_s{binary};
    argv_s.insert(argv_s.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : argv_s) argv.push_back(a.data());
    argv.push_back(nullptr);
    std::vector<std::string> env_s;
    for (char** e = environ; *e; ++e) {
      const std::string kv(*e);
      const std::string key = kv.substr(0, kv.find('='));
      bool drop = env.count(key) > 0 || key == "SPACEVLA_TOKEN";
      for (const auto& u : unset) drop |= key == u;
      if (!drop) env_s.push_back(kv);
    }
    for (const auto& [k, v] : env) env_s.push_back(k + "=" + v);
    std::vector<char*> envp;
    for (auto& e : env_s) envp.push_back(e.data());
    envp.push_back(nullptr);
    const int rc = posix_spawn(&pid_, argv[0], &actions, nullptr, argv.data(), envp.data());
    posix_spawn_file_actions_destroy(&actions);
    ::close(out[1]);
    ::close(err[1]);
    out_ = out[0];
    err_ = err[0];
    if (rc != 0) throw std::runtime_error("posix_spawn " + binary + ": " + std::strerror(rc));
  }
  ~Child() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      wait();
    }
    ::close(out_);
    ::close(err_);
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  // Reads stdout lines until one starts with `prefix`; returns the rest of it ("" when the child
  // ended or said nothing for 30 s).
  std::string wait_for_line(const std::string& prefix) {
    std::string line;
    while (true) {
      pollfd p{out_, POLLIN, 0};
      if (::poll(&p, 1, 30000) <= 0) return "";
      char c;
      if (::read(out_, &c, 1) <= 0) return "";
      stdout_ += c;
      if (c != '\n') {
        line += c;
        continue;
      }
      if (line.rfind(prefix, 0) == 0) return line.substr(prefix.size());
      line.clear();
    }
  }
  void kill(int sig) { ::kill(pid_, sig); }
  // Waits for the exit; the raw wait status.
  int wait() {
    if (pid_ > 0) {
      int status = 0;
      while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
      }
      pid_ = -1;
      status_ = status;
    }
    return status_;
  }
  // Both streams to their end (call after the child exited, or it blocks until it does).
  std::string read_stdout() { return stdout_ + drain(out_); }
  std::string read_stderr() { return drain(err_); }

 private:
  static std::string drain(int fd) {
    std::string all;
    char buf[4096];
    ssize_t n;
    while ((n = ::read(fd, buf, sizeof buf)) > 0) all.append(buf, static_cast<size_t>(n));
    return all;
  }
  pid_t pid_ = -1;
  int out_ = -1, err_ = -1;
  int status_ = 0;
  std::string stdout_;
};

// The real anchor_server binary on loopback. port 0 picks a free one; the same port again restarts it.
class AnchorServerProcess {
 public:
  AnchorServerProcess(const std::string& db, int port = 0)
      : child_(ANCHOR_SERVER_BIN, {"--listen", "127.0.0.1:" + std::to_string(port), "--db", db, "--assets",
                                   SPACEVLA_ASSETS_DIR}) {
    port_ = std::atoi(child_.wait_for_line("anchor_server listening on port ").c_str());
    if (port_ <= 0) throw std::runtime_error("anchor_server did not start: " + child_.read_stderr());
  }
  int port() const { return port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  void kill9() {
    child_.kill(SIGKILL);
    child_.wait();
  }

 private:
  Child child_;
  int port_ = 0;
};

inline std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Environment of a run through the loader: our runtime's manifest, Khronos core validation writing to
// `validation_file`, the headset's options.
inline void set_xr_env(const std::string& validation_file, const std::map<std::string, std::string>& headset) {
  ::setenv("XR_RUNTIME_JSON", SIM_HEADSET_MANIFEST, 1);
  ::setenv("XR_ENABLE_API_LAYERS", "XR_APILAYER_LUNARG_core_validation", 1);
  ::setenv("XR_CORE_VALIDATION_EXPORT_TYPE", "text", 1);
  ::setenv("XR_CORE_VALIDATION_FILE_NAME", validation_file.c_str(), 1);
  for (const char* k : {"SIM_HEADSET_TRACE", "SIM_HEADSET_REALTIME", "SIM_HEADSET_FAIL_CREATE_SESSION",
                        "SIM_HEADSET_HAPTICS_LOG", "SIM_HEADSET_PROFILE", "SIM_HEADSET_NO_HEADLESS",
                        "SIM_HEADSET_UNFOCUSED", "SIM_HEADSET_CAPTURE_DIR", "SIM_HEADSET_CAPTURE",
                        "SIM_HEADSET_EYE_SIZE"})
    ::unsetenv(k);
  for (const auto& [k, v] : headset) ::setenv(k.c_str(), v.c_str(), 1);
}

// ---- traces ------------------------------------------------------------------------------------------

// Builds a trace of aim rays given in the robot world (mapped into STAGE with T_world_stage).
class TraceBuilder {
 public:
  explicit TraceBuilder(const Eigen::Isometry3d& T_world_stage) : T_stage_world_(T_world_stage.inverse()) {
    T_stage_head_.translation() = Eigen::Vector3d(0.0, 1.6, 0.4);
  }
  // The head pose (STAGE) of the samples added after this call (default: at (0, 1.6, 0.4), level).
  TraceBuilder& head(const Eigen::Isometry3d& T_stage_head) {
    T_stage_head_ = T_stage_head;
    return *this;
  }

  // Holds the aim ray (world origin + direction) from t_s on.
  TraceBuilder& aim(double t_s, const Eigen::Vector3d& origin_world, const Eigen::Vector3d& direction_world,
                    bool select = false, bool undo = false, bool tracked = true) {
    sim_headset::TraceSample s;
    s.t_s = t_s;
    s.T_stage_head = T_stage_head_;
    const Eigen::Vector3d dir_stage = (T_stage_world_.linear() * direction_world).normalized();
    s.T_stage_aim.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d(0, 0, -1), dir_stage).toRotationMatrix();
    s.T_stage_aim.translation() = T_stage_world_ * origin_world;
    s.select = select;
    s.undo = undo;
    s.tracked = tracked;
    lines_ += sim_headset::format_trace_line(s) + "\n";
    return *this;
  }
  // A press: the button down for 0.1 s from t_s, then up for 0.1 s.
  TraceBuilder& select_at(double t_s, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
    aim(t_s, o, d);
    aim(t_s + 0.1, o, d, true);
    return aim(t_s + 0.2, o, d);
  }
  TraceBuilder& undo_at(double t_s, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
    aim(t_s, o, d);
    aim(t_s + 0.1, o, d, false, true);
    return aim(t_s + 0.2, o, d);
  }
  void write(const std::string& path) const {
    std::ofstream out(path, std::ios::trunc);
    out << "# t_s  head px py pz qw qx qy qz  aim px py pz qw qx qy qz  select undo tracked\n" << lines_;
  }

 private:
  Eigen::Isometry3d T_stage_world_;
  Eigen::Isometry3d T_stage_head_ = Eigen::Isometry3d::Identity();
  std::string lines_;
};

// An X server for the Xlib (GLX) binding: Xvfb on a free display (-displayfd), killed on destruction.
class Xvfb {
 public:
  Xvfb() : child_("/usr/bin/Xvfb", {"-displayfd", "1", "-screen", "0", "64x64x24", "-nolisten", "tcp"}) {
    display_ = ":" + child_.wait_for_line("");
    if (display_ == ":") throw std::runtime_error("Xvfb did not start: " + child_.read_stderr());
  }
  const std::string& display() const { return display_; }

 private:
  Child child_;
  std::string display_;
};

}  // namespace spacevla::xr_client::testing
