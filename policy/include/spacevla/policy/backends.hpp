// The policy backends by name: a factory keyed by the name `policy_server --backend NAME` takes.
// Built in: hold, openvla-rest, grpc. A backend that lives in another library (the privileged expert
// needs the simulator; tinyvla needs libtorch) registers itself into the registry the binary builds
// (registry.add({...})), so this library never links what those need.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "spacevla/policy/policy.hpp"

namespace spacevla::policy {

// Every backend's settings in one flat struct (each backend reads its own; the binary's --help says
// which). A new backend adds its fields here.
struct BackendOptions {
  std::chrono::milliseconds timeout{10000};  // per prediction, when the caller sets no earlier deadline
  // openvla-rest
  std::string url = "http://127.0.0.1:8000/act";
  int image_size = 224;
  // grpc
  std::string target;
  int max_message_bytes = 64 << 20;
  // tinyvla (policy/tinyvla: spacevla::tinyvla::register_tinyvla_backend)
  std::string checkpoint;
  // hold
  double hold_gripper = 1.0;
};

using BackendFactory = std::function<std::unique_ptr<Policy>(const BackendOptions&)>;

struct BackendInfo {
  std::string name;
  std::string summary;   // one line for --help
  std::string options;   // the options it reads, for --help
  BackendFactory make;
};

class BackendRegistry {
 public:
  // Throws std::invalid_argument when the name is taken or empty.
  void add(BackendInfo info);
  const BackendInfo* find(const std::string& name) const;
  std::vector<std::string> names() const;
  const std::vector<BackendInfo>& backends() const { return backends_; }
  // Throws std::invalid_argument naming `name` and the backends there are; whatever the factory
  // throws for bad options.
  std::unique_ptr<Policy> make(const std::string& name, const BackendOptions& options) const;

 private:
  std::vector<BackendInfo> backends_;
};

// hold, openvla-rest, grpc.
BackendRegistry builtin_backends();

}  // namespace spacevla::policy
