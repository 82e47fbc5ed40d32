// Registers "tinyvla" (BackendOptions::checkpoint: the checkpoint folder) into a policy_server registry.
#pragma once

#include "spacevla/policy/backends.hpp"

namespace spacevla::tinyvla {
void register_tinyvla_backend(policy::BackendRegistry& registry);
}
