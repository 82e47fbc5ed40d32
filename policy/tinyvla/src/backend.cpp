#include "spacevla/tinyvla/backend.hpp"

#include <stdexcept>

#include "spacevla/tinyvla/tinyvla_policy.hpp"

namespace spacevla::tinyvla {

void register_tinyvla_backend(policy::BackendRegistry& registry) {
  registry.add({"tinyvla",
                "SpaceVLA's own small VLA (libtorch, CPU): marked frame + instruction + robot state -> a chunk of 8 "
                "actions, temporally ensembled",
                "--checkpoint DIR (a folder written by `spacevla train`, e.g. assets/policies/tinyvla_anchors)",
                [](const policy::BackendOptions& o) -> std::unique_ptr<policy::Policy> {
                  if (o.checkpoint.empty())
                    throw std::invalid_argument("--checkpoint: required by the tinyvla backend (a checkpoint folder)");
                  return std::make_unique<TinyVlaPolicy>(o.checkpoint);
                }});
}

}  // namespace spacevla::tinyvla
