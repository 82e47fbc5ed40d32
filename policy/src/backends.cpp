#include "spacevla/policy/backends.hpp"

#include <stdexcept>

#include "spacevla/policy/hold_policy.hpp"
#include "spacevla/policy/openvla_rest_policy.hpp"
#include "spacevla/policy/remote_policy.hpp"

namespace spacevla::policy {

void BackendRegistry::add(BackendInfo info) {
  if (info.name.empty() || !info.make) throw std::invalid_argument("backend registry: a backend needs a name and a factory");
  if (find(info.name)) throw std::invalid_argument("backend registry: '" + info.name + "' is registered already");
  backends_.push_back(std::move(info));
}

const BackendInfo* BackendRegistry::find(const std::string& name) const {
  for (const BackendInfo& b : backends_)
    if (b.name == name) return &b;
  return nullptr;
}

std::vector<std::string> BackendRegistry::names() const {
  std::vector<std::string> n;
  for (const BackendInfo& b : backends_) n.push_back(b.name);
  return n;
}

std::unique_ptr<Policy> BackendRegistry::make(const std::string& name, const BackendOptions& options) const {
  const BackendInfo* b = find(name);
  if (!b) {
    std::string known;
    for (const std::string& n : names()) known += (known.empty() ? "" : ", ") + n;
    throw std::invalid_argument("backend '" + name + "' does not exist (backends: " + known + ")");
  }
  return b->make(options);
}

BackendRegistry builtin_backends() {
  BackendRegistry r;
  r.add({"openvla-rest", "OpenVLA's REST server (vla-scripts/deploy.py, POST /act, json_numpy)", "--url --image-size --timeout-ms",
         [](const BackendOptions& o) {
           OpenVlaRestOptions rest;
           rest.url = o.url;
           rest.image_size = o.image_size;
           rest.timeout = o.timeout;
           return std::make_unique<OpenVlaRestPolicy>(rest);
         }});
  r.add({"grpc", "any remote spacevla.v1.PolicyService (e.g. examples/python/policy_server.py)", "--target --timeout-ms",
         [](const BackendOptions& o) {
           RemotePolicyOptions remote;
           remote.target = o.target;
           remote.timeout = o.timeout;
           remote.max_message_bytes = o.max_message_bytes;
           return std::make_unique<RemotePolicy>(remote);
         }});
  r.add({"hold", "the null policy: zero motion, a fixed gripper command (a lower reference, plumbing checks)",
         "--hold-gripper", [](const BackendOptions& o) { return std::make_unique<HoldPolicy>(o.hold_gripper); }});
  return r;
}

}  // namespace spacevla::policy
